"""The phone labels of an input recording given as a file: a TextGrid's phone tier, checked
against the audio's length and against the corpus's phone set."""

from __future__ import annotations

from pathlib import Path

from avdb.config import ImportConfig
from avdb.errors import InputError

MAX_UNKNOWN_SHARE = 0.5   # labels with more unknown symbols than this are not phones of the corpus


def read_input_labels(labels: str | Path, duration_s: float, *, tier: str = "phones",
                      cfg: ImportConfig = ImportConfig()):
    """The intervals of ``labels``' phone tier (a file with one interval tier needs no name), which
    must cover the audio's ``duration_s`` seconds within ``cfg.label_overrun_s``."""
    from avdb.corpus.labels import read_textgrid, validate_tier

    lf = read_textgrid(labels)
    name = next(iter(lf.tiers)) if len(lf.tiers) == 1 and lf.tier(tier, required=False) is None else tier
    phones = lf.tier(name, fix="name its phone tier with --tier")
    validate_tier(str(labels), name, phones, tolerance_s=cfg.tolerance_s)
    if phones[0].start_s > cfg.label_overrun_s or phones[-1].end_s < duration_s - cfg.label_overrun_s \
            or phones[-1].end_s > duration_s + cfg.label_overrun_s:
        raise InputError(labels, f"phones cover {phones[0].start_s:.3f}–{phones[-1].end_s:.3f} s but the "
                         f"audio lasts {duration_s:.3f} s", where=f"tier {name!r}",
                         fix="label the whole recording (silences as 'sil') with this audio")
    return phones


def check_phones(names: list[str], present: set[str], *, labels=None, tier: str = "phones") -> None:
    """Refuse labels that plainly are not phones of the corpus (e.g. a word tier given as ``--tier``):
    more than half of the intervals (silences aside) carry a label no training unit has.

    present : the phones the training units have (:attr:`Selector.phone_names`)."""
    speech = [n for n in names if n != "sil"]
    if not speech:
        return
    unknown = [n for n in speech if n not in present]
    if len(unknown) > MAX_UNKNOWN_SHARE * len(speech):
        sample = ", ".join(sorted(set(unknown))[:6])
        raise InputError(labels or "labels", f"{len(unknown)} of {len(speech)} labels are not phones of the "
                         f"corpus ({sample}…)", where=f"tier {tier!r}",
                         fix="pass the phone tier with --tier (see the tiers the file holds)")
