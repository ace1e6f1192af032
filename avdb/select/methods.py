"""Named selection methods: ``paper`` (Eq. 2–4 only, the reproduction) and ``avdb`` (improved).

``avdb`` is ``paper`` plus levers, each a field of :class:`SelectConfig` that is off (0) in
``paper``; switching every lever off restores ``paper`` exactly. The built-in lever values were
chosen on the demo talker's validation split (see README, "Fidelity"); ``avdb tune`` chooses them
per store on its validation split and stores them as that store's default ``avdb`` configuration
(:func:`store_config`), which ``avdb synth`` uses. ``paper`` is never tuned.
"""

from __future__ import annotations

from avdb import levers as _levers
from avdb.config import SelectConfig, from_dict, replace
from avdb.errors import ConfigError

PAPER = SelectConfig(method="paper")
# The built-in levers (``builtin`` rows of the lever table, avdb/levers.py), chosen on the demo talker's
# validation split with the unit share held at 0.5 and kept where they hold on HPRC both ways (README,
# "Fidelity"): the phone_window guide (the 3-knot means on a corpus too small to fit it), unit_detrend,
# round_weight and the contact constraints. `avdb tune` chooses per store (its guide_blend may go to 0.75).
LEVERS: dict[str, float] = dict(_levers.BUILTIN)
# Every lever of the avdb method (0 = off, as in ``paper``), in the lever table's order.
ALL_LEVERS: tuple[str, ...] = _levers.LEVER_NAMES
AVDB = replace(PAPER, method="avdb", **LEVERS)
# The value each lever takes when the ablation switches it on (``avdb+X``) while it is off.
ON_VALUES: dict[str, float] = dict(_levers.ON_VALUES)

METHODS = {"paper": PAPER, "avdb": AVDB}


def levers_of(cfg: SelectConfig) -> dict[str, float]:
    """The levers switched on in ``cfg`` (value ≠ 0)."""
    return {k: getattr(cfg, k) for k in ALL_LEVERS if getattr(cfg, k)}


def ablations(base: SelectConfig = AVDB) -> dict[str, SelectConfig]:
    """``paper``, ``paper`` + each lever of ``base`` alone, ``base`` − each lever, ``base`` + each
    lever it leaves off (at :data:`ON_VALUES`), and ``avdb`` (= base).

    A lever that only acts through others (its ``through`` in the lever table: ``guide_window``
    and ``guide_evidence`` through ``guide_weight`` / ``guide_blend``, ``fap_smooth`` through
    ``trajectory_smooth``) is added to ``paper`` together with those of them ``base`` has on."""
    on = levers_of(base)
    out = {"paper": PAPER}
    for k, v in on.items():
        extra = {g: getattr(base, g) for g in _levers.BY_NAME[k].through if g in on}
        out[f"paper+{k}"] = replace(PAPER, method="avdb", **{k: v, **extra})
    for k in on:
        out[f"avdb-{k}"] = replace(base, **{k: 0.0})
    for k, v in ON_VALUES.items():
        if k not in on:
            out[f"avdb+{k}"] = replace(base, **{k: v})
    out["avdb"] = base
    return out


def method_config(name: str, **overrides) -> SelectConfig:
    """The named method's configuration, with the given fields changed (``None`` = keep)."""
    if name not in METHODS:
        raise ConfigError(f"--method {name!r}: use one of {', '.join(METHODS)}")
    changes = {k: v for k, v in overrides.items() if v is not None}
    return replace(METHODS[name], **changes) if changes else METHODS[name]


def store_config(store, name: str, **overrides) -> SelectConfig:
    """Method ``name``'s configuration for this store: for ``avdb`` the one ``avdb tune`` stored,
    else the built-in one (``paper`` is always the paper's); then ``overrides`` (``None`` = keep).
    One short read through plain DuckDB (a cold one-file ``avdb synth`` loads no SQLAlchemy)."""
    from avdb.store.summary import tuned_config

    base = method_config(name)
    if name == "avdb":
        with store.read() as duck:
            stored = tuned_config(duck, "avdb")
        if stored is not None:       # a lever added since that tune takes its built-in value
            from avdb.config import to_dict

            base = from_dict(SelectConfig, {**to_dict(AVDB), **stored})
    changes = {k: v for k, v in overrides.items() if v is not None}
    return replace(base, **changes) if changes else base


def unit_share(cfg: SelectConfig) -> float:
    """The least share of each output frame's motion that comes from the chosen units rather than the
    trajectory guide: 1 − ``guide_blend`` (``guide_evidence`` only lowers the guide's share; the frames
    ``contact_keep`` pins are the units' own; ``unit_detrend`` replaces the units' slow posture, on the
    FAPs whose residual from the phones is mostly slow, by the phone means' — on the demo talker 4.3 % of
    the units' motion variance, not counted here). 1 for ``paper``."""
    return 1.0 - float(cfg.guide_blend)
