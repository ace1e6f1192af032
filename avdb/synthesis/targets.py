"""Targets of an utterance (DESIGN.md §5): its phones and the MFCC thirds of each (§2.3), and the
output frame grid. One preparation for every path: a split's takes, one recording, a batch."""

from __future__ import annotations

import numpy as np

from avdb.corpus.phones import avdb_phone
from avdb.featurize.units import acoustic_vectors
from avdb.phones import is_vowel, phone_class
from avdb.select.selector import Targets


def make_targets(phones: list[str], start_s, end_s, mfcc_t: np.ndarray, mfcc: np.ndarray) -> Targets:
    """Targets from normalised phones, their intervals (s) and the input's CMS MFCCs."""
    start_s, end_s = np.asarray(start_s, float), np.asarray(end_s, float)
    return Targets(np.array(phones, dtype=object), np.array([phone_class(p) for p in phones], dtype=object),
                   np.array([is_vowel(p) for p in phones], bool), start_s, end_s,
                   acoustic_vectors(mfcc_t, mfcc, start_s, end_s))


def frame_grid(duration_s: float, fps: float) -> np.ndarray:
    """Output frame times k / fps for k = 0 … floor(duration · fps) (s)."""
    return np.arange(int(np.floor(duration_s * fps)) + 1) / fps


def prepare_targets(wav, intervals, *, basis, fps: float) -> tuple[Targets, np.ndarray]:
    """(targets, output frame times) of a recording (``avdb.corpus.audio.Wav`` at 16 kHz) and its
    phone intervals (objects with ``label``, ``start_s``, ``end_s``; labels are normalised here)."""
    from avdb.featurize.mfcc import take_mfcc

    names = [avdb_phone(iv.label, spoken_noise="spn") for iv in intervals]   # ARPAbet, or MFA's IPA mapped to it
    mt, mc = take_mfcc(wav.samples, basis=basis)
    targets = make_targets(names, [iv.start_s for iv in intervals], [iv.end_s for iv in intervals], mt, mc)
    return targets, frame_grid(wav.duration_s, fps)
