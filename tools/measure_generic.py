"""Measure the generic front end's confidence on GENERATED cases (issue 23, Build 3).

Voices: flite (slt, rms, awb, kal16) and espeak-ng (en-us, en-gb, en-us+f3), speaking public-domain
Harvard sentences; flite voices also with noise at 15 dB SNR and sped up 1.4× (time stretch).
Cases per utterance: its right text; another sentence's text (wrong); the first half of its words
(partial); plus white and pink noise, and near silence, each with a text. Audio goes to a temporary
folder and is deleted; nothing is committed.

    PYTHONPATH=. python tools/measure_generic.py [--json OUT.json]

Prints each case's confidence fields and, for the current GenericConfig, the false refusals
(right texts of the human-like flite voices refused) and false accepts (wrong, partial and noise
cases accepted); espeak-ng's right texts are reported apart (a formant voice: either outcome is
allowed when the durations are plausible).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

SENTENCES = [
    "The boy was there when the sun rose.", "A rod is used to catch pink salmon.",
    "The source of the huge river is the clear spring.", "Kick the ball straight and follow through.",
    "Help the woman get back to her feet.", "A pot of tea helps to pass the evening.",
    "Smoky fires lack flame and heat.", "The soft cushion broke the man's fall.",
    "The salt breeze came across from the sea.", "The girl at the booth sold fifty bonds.",
    "Glue the sheet to the dark blue background.", "It's easy to tell the depth of a well.",
]
FLITE = ("slt", "rms", "awb", "kal16")
ESPEAK = ("en-us", "en-gb", "en-us+f3")


def synthesize(tool: str, voice: str, text: str, out: Path) -> np.ndarray:
    from avdb.corpus.audio import read_wav

    cmd = (["flite", "-voice", voice, "-t", text, "-o", str(out)] if tool == "flite"
           else ["espeak-ng", "-v", voice, "-w", str(out), text])
    subprocess.run(cmd, check=True, capture_output=True)
    return read_wav(out).samples


def pad(x: np.ndarray, rng, s: float = 0.3) -> np.ndarray:
    """Leading and trailing pauses with a little room noise (-60 dB), as in a recording."""
    n = int(s * 16000)
    y = np.concatenate([np.zeros(n), x, np.zeros(n)]).astype(np.float32)
    return y + rng.normal(0, 1e-3, len(y)).astype(np.float32)


def with_noise(x: np.ndarray, rng, snr_db: float = 15.0) -> np.ndarray:
    p = np.mean(x[np.abs(x) > 0.01 * np.abs(x).max()] ** 2)
    return (x + rng.normal(0, np.sqrt(p / 10 ** (snr_db / 10)), len(x))).astype(np.float32)


def pink(n: int, rng) -> np.ndarray:
    f = np.fft.rfftfreq(n, 1 / 16000)
    spec = (rng.normal(size=len(f)) + 1j * rng.normal(size=len(f))) / np.sqrt(np.maximum(f, 20))
    y = np.fft.irfft(spec, n)
    return (0.1 * y / y.std()).astype(np.float32)


def cases(tmp: Path):
    """(voice, kind, text, samples, expected_ok or None) for every generated case."""
    import librosa

    rng = np.random.default_rng(23)
    for tool, voices in (("flite", FLITE), ("espeak", ESPEAK)):
        for voice in voices:
            for i, s in enumerate(SENTENCES):
                x = pad(synthesize(tool, voice, s, tmp / "x.wav"), rng)
                variants = [("", x)]
                if tool == "flite":
                    variants += [("+noise15", with_noise(x, rng)),
                                 ("+fast1.4", librosa.effects.time_stretch(x, rate=1.4).astype(np.float32))]
                for tag, y in variants:
                    name = f"{tool}:{voice}{tag}"
                    yield name, "right", s, y, (True if tool == "flite" else None)
                    yield name, "wrong", SENTENCES[(i + 5) % len(SENTENCES)], y, False
                    words = s.split()
                    yield name, "partial", " ".join(words[: max(1, len(words) // 2)]), y, False
    for i, s in enumerate(SENTENCES[:6]):
        n = int(16000 * (2.0 + 0.3 * i))
        yield "white-noise", "noise", s, (0.1 * rng.normal(size=n)).astype(np.float32), False
        yield "pink-noise", "noise", s, pink(n, rng), False
        yield "near-silence", "noise", s, (1e-3 * rng.normal(size=n)).astype(np.float32), False


def main(argv: list[str]) -> None:
    from avdb.align.generic import align_text

    for tool in ("flite", "espeak-ng"):
        if shutil.which(tool) is None:
            sys.exit(f"{tool} is not installed (apt-get install -y {tool})")
    rows = []
    tmp = Path(tempfile.mkdtemp(prefix="avdb-generic-"))
    try:
        for voice, kind, text, x, expected in cases(tmp):
            c = align_text(x, text).confidence
            rows.append({"voice": voice, "kind": kind, "expected_ok": expected, **c.to_dict()})
            print(f"{voice:22s} {kind:8s} ok={c.ok!s:5s} end={c.reached_end!s:5s} expl={c.explained} "
                  f"impl={c.implausible:.2f} fit={c.fit} | {c.describe()[:90]}", flush=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    report(rows)
    if "--json" in argv:
        Path(argv[argv.index("--json") + 1]).write_text(json.dumps(rows, indent=1))


def report(rows: list[dict]) -> None:
    should = [r for r in rows if r["expected_ok"] is True]
    refuse = [r for r in rows if r["expected_ok"] is False]
    fr = [r for r in should if not r["ok"]]
    fa = [r for r in refuse if r["ok"]]
    print(f"\nfalse refusals: {len(fr)} of {len(should)} right-text cases of the flite voices")
    for r in fr:
        print("   ", r["voice"], r["problems"])
    print(f"false accepts: {len(fa)} of {len(refuse)} wrong / partial / noise cases")
    for kind in ("wrong", "partial", "noise"):
        k = [r for r in refuse if r["kind"] == kind]
        print(f"    {kind}: {sum(r['ok'] for r in k)} of {len(k)} accepted")
    es = [r for r in rows if r["expected_ok"] is None]
    print(f"espeak-ng right texts: {sum(r['ok'] for r in es)} of {len(es)} accepted")
    for field in ("fit", "explained", "implausible"):
        for kind in ("right", "wrong", "partial"):
            v = [r[field] for r in rows if r["kind"] == kind and r["voice"].startswith("flite") and r[field] is not None]
            if v:
                print(f"  {field:11s} {kind:8s} n={len(v):3d} min={min(v):7.3f} p5={np.percentile(v, 5):7.3f} "
                      f"median={np.median(v):7.3f} p95={np.percentile(v, 95):7.3f} max={max(v):7.3f}")


if __name__ == "__main__":
    main(sys.argv[1:])
