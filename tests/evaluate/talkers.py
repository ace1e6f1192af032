"""Constructed recorded streams for the perceptual measures' tests (tests/evaluate): a talker
whose lips do on each phone what the measures look for."""

from __future__ import annotations

import numpy as np

from avdb.config import FAP_IDS

FPS = 75.0
COL = {f: FAP_IDS.index(f) for f in FAP_IDS}
PHONES = ("p", "b", "m", "f", "v", "uw", "w", "aa", "s", "sil")


def talker(seed: int = 0, n_takes: int = 3, n: int = 300, phones: tuple[str, ...] = PHONES):
    """(frames [N, 15] FAPU, take [N], time [N] s, phone intervals) of ``n_takes`` takes of ``n``
    frames at 75 fps: closed lips on /p b m/, lower lip raised on /f v/, corners together and lips
    forward on /uw ow w/, slow drift elsewhere, nearly still in /sil/; phones drawn from ``phones``."""
    rng = np.random.default_rng(seed)
    frames, takes, times, ph = [], [], [], {"take_id": [], "phone": [], "start_s": [], "end_s": []}
    for k in range(n_takes):
        t = np.arange(n) / FPS
        x = np.cumsum(rng.normal(size=(n, 15)), axis=0)
        x = np.apply_along_axis(lambda c: np.convolve(c, np.ones(9) / 9, mode="same"), 0, x)
        b = 0.0
        while b < t[-1] - 0.2:
            d = rng.uniform(0.06, 0.15)
            p = str(rng.choice(list(phones)))
            ph["take_id"].append(k)
            ph["phone"].append(p)
            ph["start_s"].append(b)
            ph["end_s"].append(b + d)
            m = (t >= b) & (t < b + d)
            x[m, COL[51]] = (80 if p in "pbm" else -40) + rng.normal(0, 3, m.sum())
            x[m, COL[52]] = (120 if p in "pbm" else 90 if p in "fv" else -60) + rng.normal(0, 3, m.sum())
            for f in (57, 58):
                x[m, COL[f]] = (90 if p in "fv" else -20) + rng.normal(0, 3, m.sum())
            for f in (53, 54):
                x[m, COL[f]] = (-70 if p in ("uw", "w") else 10) + rng.normal(0, 3, m.sum())
            for f in (16, 17):
                x[m, COL[f]] = (60 if p in ("uw", "w") else -5) + rng.normal(0, 3, m.sum())
            if p == "sil":
                x[m] = x[m][:1] + rng.normal(0, 0.2, (m.sum(), 15))
            b += d
        frames.append(x)
        takes.append(np.full(n, k))
        times.append(t)
    return np.vstack(frames), np.concatenate(takes), np.concatenate(times), {k: np.array(v) for k, v in ph.items()}
