"""Online synthesis (DESIGN.md §14): ``avdb stream`` and ``avdb live``.

Audio in as it arrives, animation frames out, each decided once the look-ahead of later audio is in:

- ``features.py``  — MFCC frames as the samples come in (the offline analysis, causal);
- ``frontend.py``  — incremental phone decoding behind one interface: known labels, the corpus
  aligner (``corpus_frontend.py``: the store's HMMs, frame-synchronous Viterbi), pocketsphinx
  (``generic_frontend.py``), and ``auto`` (both until the speaker model decides);
- ``engine.py``    — the online synthesizer: the offline unit selection on a window of phones,
  fixed-lag Viterbi and fixed-lag smoothing (``avdb/select/online.py``), ARKit weights;
- ``model.py``     — what the streams of one store share (warm selector, calibration, aligner);
- ``sources.py``, ``targets.py``, ``stream.py`` — ``avdb stream``: WAV / stdin PCM / microphone in,
  JSON lines / VMC over OSC / Live Link Face UDP out, measured;
- ``server.py``, ``page/`` — ``avdb live``: the page (microphone → AudioWorklet → WebSocket) and
  the sessions;
- ``measure.py``   — latency, sustained streams and the look-ahead sweep (``avdb bench``, README).
"""
