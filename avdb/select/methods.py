"""Named selection methods: ``paper`` (Eq. 2–4 only, the reproduction) and ``avdb`` (improved).

``avdb`` is ``paper`` plus levers, each a field of :class:`SelectConfig` that is off (0) in
``paper``; switching every lever off restores ``paper`` exactly. The lever values were chosen on
the demo talker's validation split (see README, "Fidelity").
"""

from __future__ import annotations

from avdb.config import SelectConfig, replace
from avdb.errors import ConfigError

PAPER = SelectConfig(method="paper")
AVDB = replace(PAPER, method="avdb")

METHODS = {"paper": PAPER, "avdb": AVDB}


def method_config(name: str) -> SelectConfig:
    if name not in METHODS:
        raise ConfigError(f"--method {name!r}: use one of {', '.join(METHODS)}")
    return METHODS[name]
