"""The tunables of unit selection, one row each: the one table that :class:`avdb.config.SelectConfig`
(defaults), the ablation (:mod:`avdb.select.methods`), ``avdb tune`` (its grid), ``avdb evaluate
--sweep`` (what may be swept) and the report (which levers a configuration switches on) read.

A *lever* is a field of ``SelectConfig`` that is off (0) in the ``paper`` method and that the
``avdb`` method may switch on; switching every lever off restores ``paper`` exactly. Other rows
(``alpha``, ``candidates``, ``prefilter``) are weights of the paper's own selection: they have no
"on" value, and ``paper`` keeps its value whatever a tune chose for ``avdb``.

The order of the rows is the order ``avdb tune`` visits them (its coordinate search depends on
it: a row moved changes what a tune chooses) and the order of the ablation's runs.

Imports nothing of avdb (``avdb.config`` reads it).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Lever:
    """One tunable of :class:`avdb.config.SelectConfig`."""

    name: str                     # the SelectConfig field
    paper_value: float            # its value in ``paper`` (and the field's default): 0 = off for a lever
    on_value: float | None        # the value the ablation switches it on to (``avdb+X``, ``paper+X``);
                                  # None: not a lever (a weight of the paper's selection)
    grid: tuple[float, ...]       # the values ``avdb tune`` tries (empty: never tuned; a constraint such as
                                  # contact_keep stays at its built-in value, whatever CC a tune would gain)
    doc: str                      # one line: what it does
    builtin: bool = False         # on (at ``on_value``) in the built-in ``avdb`` method
    through: tuple[str, ...] = ()  # levers it only acts through: ``paper+X`` switches them on too
    bounds: tuple[float, float] = (0.0, float("inf"))   # the values that mean something (SelectConfig checks)

    @property
    def is_lever(self) -> bool:
        return self.on_value is not None

    @property
    def kind(self) -> type:
        """The type a swept value is parsed as (int for counts, float for the rest)."""
        return type(self.paper_value)


TABLE: tuple[Lever, ...] = (
    Lever("guide_window", 0.0, 1.0, (0.0, 1.0),
          "1: the phone_window regressor (Taylor et al. 2017) is the guide of guide_weight / guide_blend "
          "instead of the 3-knot phone-in-context means (where the training split has a median of "
          "window_min_units units per phone; fewer: the means)", through=("guide_weight", "guide_blend"),
          builtin=True, bounds=(0.0, 1.0)),
    Lever("guide_blend", 0.0, 0.5, (0.0, 0.25, 0.5, 0.75),
          "share of the statistical trajectory target mixed into every output frame (< 1: part of every "
          "frame stays from recorded units)", builtin=True, bounds=(0.0, 1.0)),
    Lever("guide_weight", 0.0, 10.0, (0.0, 3.0, 10.0, 30.0),
          "target cost of a unit's distance to the trajectory target of its phone in this class context "
          "at 1/4, 1/2, 3/4 of the phone (x d_med)", builtin=True),
    Lever("trajectory_smooth", 0.0, 25.0, (0.0, 15.0, 25.0, 40.0),
          "minimum-acceleration smoothing of the concatenated output, time constant in ms", builtin=True, bounds=(0.0, 1000.0)),
    Lever("class_weight", 0.0, 1.0, (0.0, 0.5, 1.0, 2.0),
          "target cost per context neighbour whose phone class (viseme) differs (x d_med)", builtin=True),
    Lever("join_velocity", 0.0, 1.0, (0.0, 1.0, 3.0),
          "weight of the velocity (delta FAP, FAPU per frame) mismatch in the join cost (Eq. 4)"),
    Lever("warp_natural", 0.0, 1.0, (0.0, 0.5, 1.0),
          "0: each unit warped linearly onto its target; 1: units play at their own recorded speed about "
          "their centre (phone-internal timing kept)", bounds=(0.0, 1.0)),
    Lever("fap_smooth", 0.0, 1.0, (0.0, 1.0),
          "1: trajectory_smooth per FAP, scaled by each FAP's recorded time constant (training split); "
          "0: one time constant for all", through=("trajectory_smooth",), bounds=(0.0, 1.0)),
    Lever("lead_ms", 0.0, 10.0, (-20.0, -10.0, 0.0, 10.0, 20.0, 30.0),
          "the output at t shows the selected motion at t + lead_ms (lips lead the sound), ms", bounds=(-200.0, 200.0)),
    Lever("guide_evidence", 0.0, 5.0, (0.0, 3.0, 10.0, 30.0),
          "k (units): a target's guide weight (guide_weight, guide_blend) x n/(n + k), n = training units "
          "of its phone (a guide resting on few units is trusted less); 0: full weight",
          through=("guide_weight", "guide_blend")),
    Lever("mfcc_normalise", 0.0, 1.0, (0.0, 1.0),
          "1: the spectral part of Eq. 3 compares MFCCs normalised per speaker (store units: cepstral mean "
          "and variance of each speaker's units) and per utterance (the input), so another person's voice "
          "meets the units on one scale (DESIGN §13); 0: as recorded (CMS per take only)", bounds=(0.0, 1.0)),
    Lever("duration_weight", 0.0, 1.0, (0.0, 0.5, 1.0, 2.0),
          "target cost of |log(unit duration / target duration)| (x d_med): units of the target's length "
          "need less time warping"),
    Lever("unit_detrend", 0.0, 0.5, (),
          "window (s) of each training take's slow departure from its phone-in-context means (a drift of "
          "the corners or jaw, a posture: in no input), removed from the units' motion before they are "
          "joined and played (only FAPs whose residual is mostly slow: detrend_share); 0: units as recorded",
          builtin=True, bounds=(0.0, 60.0)),
    Lever("round_weight", 0.0, 3.0, (),
          "target cost of a /uw ow w/ unit's shortfall in peak corner narrowing and protrusion below the "
          "trajectory target's (x d_med, in the guide's scale): units that round less than the talker does "
          "cost more", builtin=True),
    Lever("contact_keep", 0.0, 1.0, (),
          "1: the smoothing solve keeps the chosen units' contacts as equality constraints: the peak closure "
          "(FAP 51 + 52) of each /p b m/, the lower-lip raise (FAP 52, 57, 58) of each /f v/, the narrowing and "
          "protrusion (FAP 53, 54, 16, 17) of each /uw ow w/, at the unit's own peak frame", builtin=True, bounds=(0.0, 1.0)),
    Lever("lip_floor", 0.0, 1.0, (),
          "1: the lip closure FAP 51 + 52 never exceeds the training speaker's closed level (median at mid "
          "/p b m/): the lips never pass through each other (an inequality constraint of the smoothing solve)",
          builtin=True, bounds=(0.0, 1.0)),
    Lever("alpha", 0.5, None, (0.3, 0.5, 0.7),
          "Eq. 2: the weight of the target cost against the join cost (each over its training median)"),
    Lever("candidates", 30, None, (15, 30, 60),
          "candidates kept per target after the target cost (before the training successors are added)"),
    Lever("prefilter", 200, None, (),
          "candidates the SQL pre-filter passes per target (by context agreement)"),
)

BY_NAME: dict[str, Lever] = {t.name: t for t in TABLE}
# The levers of the avdb method (0 = off, as in ``paper``), in table order.
LEVER_NAMES: tuple[str, ...] = tuple(t.name for t in TABLE if t.is_lever)
# The built-in avdb method: these levers on at their ``on_value``.
BUILTIN: dict[str, float] = {t.name: t.on_value for t in TABLE if t.builtin and t.on_value is not None}
# The value each lever takes when the ablation switches it on.
ON_VALUES: dict[str, float] = {t.name: t.on_value for t in TABLE if t.on_value is not None}
# ``avdb tune``'s coordinate-search grid, in the order it visits the rows.
GRID: dict[str, tuple] = {t.name: t.grid for t in TABLE if t.grid}
# What ``avdb evaluate --sweep KEY=…`` accepts, with the type its values are parsed as.
SWEEPABLE: dict[str, type] = {t.name: t.kind for t in TABLE}


def paper_value(name: str):
    """The ``paper`` value (SelectConfig's default) of tunable ``name``."""
    return BY_NAME[name].paper_value
