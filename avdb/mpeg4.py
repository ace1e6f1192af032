"""The constants of the MPEG-4 face animation standard avdb uses (DESIGN.md §4), defined once.

At the bottom of the house: every layer may import this module, and it imports nothing of avdb
(and no numpy at import time: ``avdb info`` stays fast).

MPEG-4 axes: +x toward the face's left, +y up, +z forward out of the face. A FAP (facial animation
parameter) is the displacement Δ of its FDP (facial definition point) from the neutral pose along
one axis, with a sign, divided by a FAPU (a neutral-face distance / 1024).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

# The 15 lip and jaw FAPs of the paper (groups 2 and 8), in the order of every FAP array.
FAP_IDS: tuple[int, ...] = (3, 14, 15, 16, 17, 51, 52, 53, 54, 55, 56, 57, 58, 59, 60)
FAP_COLUMNS: tuple[str, ...] = tuple(f"fap{i}" for i in FAP_IDS)   # store columns fap3 … fap60

FAP_NAMES: dict[int, str] = {
    3: "open_jaw", 14: "thrust_jaw", 15: "shift_jaw", 16: "push_b_lip", 17: "push_t_lip",
    51: "lower_t_midlip_o", 52: "raise_b_midlip_o", 53: "stretch_l_cornerlip_o",
    54: "stretch_r_cornerlip_o", 55: "lower_t_lip_lm_o", 56: "lower_t_lip_rm_o",
    57: "raise_b_lip_lm_o", 58: "raise_b_lip_rm_o", 59: "raise_l_cornerlip_o",
    60: "raise_r_cornerlip_o",
}

# FAP id → (FDP, FAPU name, axis index, sign); value = sign · Δ[axis] / FAPU.
FAP_TABLE: dict[int, tuple[str, str, int, float]] = {
    3: ("2.1", "MNS", 1, -1.0), 14: ("2.1", "MNS", 2, +1.0), 15: ("2.1", "MW", 0, -1.0),
    16: ("2.3", "MNS", 2, +1.0), 17: ("2.2", "MNS", 2, +1.0),
    51: ("8.1", "MNS", 1, -1.0), 52: ("8.2", "MNS", 1, +1.0),
    53: ("8.3", "MW", 0, +1.0), 54: ("8.4", "MW", 0, -1.0),
    55: ("8.5", "MNS", 1, -1.0), 56: ("8.6", "MNS", 1, -1.0),
    57: ("8.7", "MNS", 1, +1.0), 58: ("8.8", "MNS", 1, +1.0),
    59: ("8.3", "MNS", 1, +1.0), 60: ("8.4", "MNS", 1, +1.0),
}


def _fdp_key(fdp: str) -> tuple[int, ...]:
    return tuple(int(p) for p in fdp.split("."))


# The FDPs the 15 FAPs move, in FDP order: 2.1, 2.2, 2.3, 8.1 … 8.8.
FAP_FDPS: tuple[str, ...] = tuple(sorted({fdp for fdp, _, _, _ in FAP_TABLE.values()}, key=_fdp_key))

# FAPU name → (FDP a, FDP b, axis): the unit is (a[axis] − b[axis]) / FAPU_DIVISOR of the neutral face.
FAPU_DEFINITIONS: dict[str, tuple[str, str, int]] = {
    "MNS": ("9.15", "2.2", 1),    # mouth–nose separation
    "MW": ("8.3", "8.4", 0),      # mouth width
    "ENS": ("3.5", "9.15", 1),    # eye–nose separation
    "ES": ("3.5", "3.6", 0),      # eye separation
}
FAPU_NAMES: tuple[str, ...] = tuple(FAPU_DEFINITIONS)
FAPU_DIVISOR = 1024.0


def fapu_of(neutral: dict) -> dict[str, float]:
    """FAPU (mm per unit) measured on neutral FDP positions (FDP id → (x, y, z) mm, MPEG-4 axes):
    every unit whose two FDPs are given (no overrides, no checks; see ``avdb.featurize.fap.fapu``)."""
    return {name: float(neutral[a][axis] - neutral[b][axis]) / FAPU_DIVISOR
            for name, (a, b, axis) in FAPU_DEFINITIONS.items() if a in neutral and b in neutral}


def fdp_displacements(fap_values: np.ndarray, units: dict[str, float]) -> dict[str, np.ndarray]:
    """The inverse of the FAP definition: FDP id → [shape=(n, 3)] displacement (mm) implied by
    FAPs [shape=(n, 15)] (columns in ``FAP_IDS`` order; NaN moves nothing) and FAPU ``units``
    (name → mm). Used by the demo talker (to place markers) and the report's player."""
    import numpy as np

    disp: dict[str, np.ndarray] = {}
    for j, fap_id in enumerate(FAP_IDS):
        fdp, unit, axis, sign = FAP_TABLE[fap_id]
        d = disp.setdefault(fdp, np.zeros((fap_values.shape[0], 3)))
        d[:, axis] += sign * np.nan_to_num(fap_values[:, j]) * units[unit]
    return disp
