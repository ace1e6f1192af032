// avdb live: the microphone to 16 kHz mono s16le, in chunks (an AudioWorklet; sampleRate is the context's).
// Channels are averaged, a 4th-order Butterworth low-pass at 7 kHz keeps aliasing out, then each 16 kHz
// sample is read by linear interpolation between the two filtered input samples around it.
class AvdbPcm16k extends AudioWorkletProcessor {
  constructor(options) {
    super();
    var o = (options && options.processorOptions) || {};
    this.chunk = o.chunk || 320;
    this.step = sampleRate / 16000;          // input samples per output sample
    this.next = 0;                           // input position (in samples, from the previous sample) of the next output
    this.prev = 0;
    this.out = new Int16Array(this.chunk);
    this.n = 0;
    this.stages = [this.biquad(0.5412), this.biquad(1.3066)];   // Butterworth Q of the two sections
  }
  biquad(q) {
    var fc = Math.min(7000, 0.45 * sampleRate), w = 2 * Math.PI * fc / sampleRate, a = Math.sin(w) / (2 * q), c = Math.cos(w);
    var a0 = 1 + a;
    return { b0: (1 - c) / 2 / a0, b1: (1 - c) / a0, b2: (1 - c) / 2 / a0, a1: -2 * c / a0, a2: (1 - a) / a0,
             x1: 0, x2: 0, y1: 0, y2: 0 };
  }
  filter(x) {
    for (var i = 0; i < this.stages.length; i++) {
      var s = this.stages[i], y = s.b0 * x + s.b1 * s.x1 + s.b2 * s.x2 - s.a1 * s.y1 - s.a2 * s.y2;
      s.x2 = s.x1; s.x1 = x; s.y2 = s.y1; s.y1 = y; x = y;
    }
    return x;
  }
  process(inputs) {
    var input = inputs[0];
    if (!input || !input.length) return true;
    var len = input[0].length, chans = input.length;
    for (var i = 0; i < len; i++) {
      var v = 0;
      for (var c = 0; c < chans; c++) v += input[c][i];
      var cur = this.filter(v / chans);
      // outputs fall between the previous filtered sample (position 0) and this one (position 1)
      while (this.next <= 1) {
        var y = this.prev + (cur - this.prev) * this.next;
        this.out[this.n++] = Math.max(-32768, Math.min(32767, Math.round(y * 32767)));
        if (this.n === this.chunk) {
          this.port.postMessage(this.out.buffer, [this.out.buffer]);
          this.out = new Int16Array(this.chunk);
          this.n = 0;
        }
        this.next += this.step;
      }
      this.next -= 1;
      this.prev = cur;
    }
    return true;
  }
}
registerProcessor("avdb-pcm16k", AvdbPcm16k);
