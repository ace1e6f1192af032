"""Named selection methods: ``paper`` (Eq. 2–4 only, the reproduction) and ``avdb`` (improved).

``avdb`` is ``paper`` plus levers, each a field of :class:`SelectConfig` that is off (0) in
``paper``; switching every lever off restores ``paper`` exactly. The lever values were chosen on
the demo talker's validation split (see README, "Fidelity").
"""

from __future__ import annotations

from avdb.config import SelectConfig, replace
from avdb.errors import ConfigError

PAPER = SelectConfig(method="paper")
# Chosen on the demo talker's validation split (README, "Fidelity"): the CC curve is flat for
# guide_blend 0.5…0.8 (0.838…0.843); 0.5 keeps half of every frame from the recorded units.
LEVERS = {"trajectory_smooth": 25.0, "class_weight": 1.0, "guide_weight": 10.0, "guide_blend": 0.5}
AVDB = replace(PAPER, method="avdb", **LEVERS)

METHODS = {"paper": PAPER, "avdb": AVDB}


def ablations() -> dict[str, SelectConfig]:
    """``paper``, ``paper`` + each lever alone, ``avdb`` − each lever, and ``avdb``."""
    out = {"paper": PAPER}
    for k, v in LEVERS.items():
        out[f"paper+{k}"] = replace(PAPER, method="avdb", **{k: v})
    for k in LEVERS:
        out[f"avdb-{k}"] = replace(AVDB, **{k: 0.0})
    out["avdb"] = AVDB
    return out


def method_config(name: str, **overrides) -> SelectConfig:
    """The named method's configuration, with the given fields changed (``None`` = keep)."""
    if name not in METHODS:
        raise ConfigError(f"--method {name!r}: use one of {', '.join(METHODS)}")
    changes = {k: v for k, v in overrides.items() if v is not None}
    return replace(METHODS[name], **changes) if changes else METHODS[name]
