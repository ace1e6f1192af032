"""Measure speaker detection for ``--aligner auto`` (issue 23, Build 2): how often the choice is right.

A demo store's speaker model (``align/speaker.py``) is fitted on a demo corpus (seed 0) and its
threshold calibrated on that corpus's own held-out takes. It is then asked about recordings it
does not hold:
- demo-talker takes generated with other seeds (the store's speaker: should be accepted);
- HPRC F01 and M01 (../shared/data/real), the shared real voices and espeak (../shared/data/voices),
  and generated flite / espeak-ng voices when installed (foreign: should be refused).

    PYTHONPATH=. python tools/measure_speaker.py
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

SHARED = Path(__file__).resolve().parents[3] / "shared" / "data"
if not SHARED.is_dir():
    SHARED = Path("/work/shared/data")


def demo_takes(folder: Path) -> list[np.ndarray]:
    from avdb.corpus.audio import read_wav
    from avdb.featurize.mfcc import take_mfcc

    return [take_mfcc(read_wav(w).samples)[1] for w in sorted(folder.glob("*.wav")) if w.stem != "neutral"]


def foreign(tmp: Path) -> dict[str, np.ndarray]:
    from avdb.corpus.adapters.hprc import hprc_audio
    from avdb.corpus.audio import read_wav, resample
    from avdb.featurize.mfcc import take_mfcc

    out = {}
    for mat in sorted((SHARED / "real").glob("hprc*/*.mat")):
        y, sr = hprc_audio(mat)
        out[f"hprc:{mat.stem}"] = take_mfcc(resample(y.astype(np.float32), sr, 16000))[1]
    for wav in sorted((SHARED / "voices").glob("*.wav")):
        out[f"voices:{wav.stem}"] = take_mfcc(read_wav(wav).samples)[1]
    text = "The salt breeze came across from the sea."
    for tool, voices in (("flite", ("slt", "rms", "awb", "kal16")), ("espeak-ng", ("en-us", "en-gb", "en-us+f3"))):
        if shutil.which(tool) is None:
            continue
        for v in voices:
            f = tmp / "x.wav"
            cmd = ["flite", "-voice", v, "-t", text, "-o", str(f)] if tool == "flite" else \
                ["espeak-ng", "-v", v, "-w", str(f), text]
            subprocess.run(cmd, check=True, capture_output=True)
            out[f"{tool}:{v}"] = take_mfcc(read_wav(f).samples)[1]
    return out


def main() -> None:
    from avdb.align.speaker import fit_speakers, identify
    from avdb.corpus.demo import DemoConfig, generate_corpus

    tmp = Path(tempfile.mkdtemp(prefix="avdb-speaker-"))
    try:
        store = demo_takes(generate_corpus(tmp / "store", DemoConfig(sentences=20, reps=4, test_sentences=4, seed=0)))
        model = fit_speakers({"demo": store})
        print(f"demo store: {len(store)} takes; threshold {model.thresholds[0]:.2f} (held-out low "
              f"{model.holdout_low[0]:.2f}, median {model.holdout_median[0]:.2f}) nats per frame")
        new = []
        for seed in (1, 2, 3):
            new += demo_takes(generate_corpus(tmp / f"new{seed}", DemoConfig(sentences=8, reps=2, test_sentences=2,
                                                                             seed=seed)))
        got = [identify(model, x) for x in new]
        ok = sum(g.speaker == "demo" for g in got)
        sc = np.array([g.score for g in got])
        print(f"demo takes not in the store (seeds 1-3): {ok} of {len(got)} chosen as the corpus speaker "
              f"(scores {sc.min():.2f} … {np.median(sc):.2f} … {sc.max():.2f})")
        other = foreign(tmp)
        wrong = 0
        for name, x in other.items():
            g = identify(model, x)
            wrong += g.speaker is not None
            print(f"  {name:40s} {'ACCEPTED (wrong)' if g.speaker else 'generic'}  score {g.score:8.2f}")
        print(f"foreign voices: {len(other) - wrong} of {len(other)} sent to the generic front end")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
