"""Featurize a validated session: markers → FAPs (head motion removed, upright, FAPU) and
audio → MFCC. Arrays in, arrays out; no SQL (the importer stores what this returns)."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from avdb.config import FapConfig, MfccConfig
from avdb.corpus.session import SessionData, TakeData
from avdb.featurize.fap import apply_axes, faps, fapu, upright_rotation
from avdb.featurize.head_motion import remove_head_motion
from avdb.featurize.lowpass import lowpass
from avdb.featurize.mfcc import take_mfcc
from avdb.featurize.units import unit_vectors

NEUTRAL_TAKE_S = 0.5


@dataclass(frozen=True)
class TakeFeatures:
    mfcc_t: np.ndarray      # [shape=(n_mfcc_frames,)] s
    mfcc: np.ndarray        # [shape=(n_mfcc_frames, 16)] cepstral-mean subtracted
    fap_t: np.ndarray       # [shape=(n_mocap_frames,)] s
    fap: np.ndarray         # [shape=(n_mocap_frames, 15)] FAPU, NaN = not captured
    units: np.ndarray       # [shape=(n_phones, 78)] per phone interval: a(u) (48) | first FAPs | last FAPs


@dataclass(frozen=True)
class SessionFeatures:
    takes: list[TakeFeatures]
    fapu: dict[str, float]             # mm per FAPU
    fapu_source: str
    neutral: dict[str, list[float]]    # FDP → neutral position (MPEG-4 axes, mm)
    neutral_source: str


def corrected_markers(data: SessionData, pool=None, *, fap_cfg: FapConfig = FapConfig()) -> list[np.ndarray]:
    """Per take [shape=(n_frames, n_markers, 3)]: MPEG-4 axes, low-passed (the session's
    ``lowpass_hz``), head motion removed.

    The reference head pose is the head markers' first (filtered) frame of the session's first
    take. ``pool`` (an executor) spreads the takes over threads (the SVDs release the GIL)."""
    spec = data.spec

    def filtered(take) -> np.ndarray:
        return lowpass(apply_axes(take.markers.xyz, spec.axes), take.markers.rate,
                       cutoff_hz=spec.lowpass_hz, order=fap_cfg.lowpass_order)

    mapper = pool.map if pool is not None else map
    xyz = list(mapper(filtered, data.takes))
    if not spec.head:
        return xyz
    first = data.takes[0]
    reference = xyz[0][0, [first.markers.index(h) for h in spec.head], :]
    return list(mapper(lambda args: remove_head_motion(args[0], [args[1].markers.index(h) for h in spec.head],
                                                       reference), zip(xyz, data.takes)))


def silence_mask(take: TakeData, phone_map: str = "") -> np.ndarray:
    from avdb.corpus.phones import avdb_phone

    t = take.markers.times()
    mask = np.zeros(len(t), bool)
    for iv in take.phones:
        if avdb_phone(iv.label, phone_map, spoken_noise="spn") == "sil":     # as import stores the phone
            mask |= (t >= iv.start_s) & (t < iv.end_s)
    return mask


def neutral_pose(data: SessionData, xyz: list[np.ndarray]) -> tuple[list[np.ndarray], str]:
    """Neutral marker positions per take (the same array for all but ``silence-per-take``)."""
    mode = data.spec.neutral
    if mode in ("silence", "silence-per-take"):
        masks = [silence_mask(t, data.spec.phone_map) for t in data.takes]
        if mode == "silence-per-take":
            return [np.median(x[m] if m.any() else x[: _n(t)], axis=0)
                    for x, m, t in zip(xyz, masks, data.takes)], "silence median per take"
        frames = [x[m] for x, m in zip(xyz, masks) if m.any()]
        if frames:
            n = np.median(np.concatenate(frames), axis=0)
            return [n] * len(xyz), "silence median"
        first = data.takes[0]
        return [np.median(xyz[0][: _n(first)], axis=0)] * len(xyz), f"first {NEUTRAL_TAKE_S} s of {first.name}"
    k = [t.name for t in data.takes].index(mode)
    n = np.median(xyz[k][: _n(data.takes[k])], axis=0)
    return [n] * len(xyz), f"first {NEUTRAL_TAKE_S} s of {mode}"


def _n(take: TakeData) -> int:
    return max(1, int(NEUTRAL_TAKE_S * take.markers.rate))


def fdp_positions(xyz: np.ndarray, take: TakeData, markers: dict[str, str]) -> dict[str, np.ndarray]:
    return {fdp: xyz[..., take.markers.index(label), :] for fdp, label in markers.items()
            if label in take.markers.labels}


def featurize_session(data: SessionData, *, mfcc_cfg: MfccConfig = MfccConfig(),
                      fapu_defaults: dict[str, float] | None = None) -> SessionFeatures:
    """Features of every take of ``data`` (DESIGN.md §4)."""
    spec = data.spec
    with ThreadPoolExecutor(max_workers=2) as pool:
        xyz = corrected_markers(data, pool)
    neutrals, neutral_source = neutral_pose(data, xyz)
    first = fdp_positions(neutrals[0], data.takes[0], spec.markers)
    if "3.5" in first and "3.6" in first:
        R = upright_rotation(first["3.5"], first["3.6"])
        xyz = [x @ R.T for x in xyz]
        neutrals = [n @ R.T for n in neutrals]
        neutral_source += ", eye line levelled"
    neutral0 = fdp_positions(neutrals[0], data.takes[0], spec.markers)
    units, fapu_source = fapu(neutral0, spec.fapu, fapu_defaults)
    def one(args) -> TakeFeatures:
        take, x, n = args
        f = faps(fdp_positions(x, take, spec.markers), fdp_positions(n, take, spec.markers), units,
                 captured_axes=spec.captured_axes)
        mt, mc = take_mfcc(take.audio.samples, cfg=mfcc_cfg)
        ft = take.markers.times()
        start = np.array([iv.start_s for iv in take.phones], float)
        end = np.array([iv.end_s for iv in take.phones], float)
        return TakeFeatures(mt, mc, ft, f, unit_vectors(mt, mc, ft, f, start, end))

    with ThreadPoolExecutor(max_workers=2) as pool:   # FFTs release the GIL
        takes = list(pool.map(one, zip(data.takes, xyz, neutrals)))
    return SessionFeatures(takes, units, fapu_source,
                           {k: [float(v) for v in p] for k, p in neutral0.items()}, neutral_source)
