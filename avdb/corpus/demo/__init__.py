"""The demo talker (DESIGN.md §8): a deterministic synthetic audio-visual corpus generator.

Stages, for one seed:
  prompts   — sentences of 5–9 CMU-dictionary words, chosen greedily for diphone coverage
  timing    — per-phone durations × a per-take speaking rate × jitter, silences at the edges
  visual    — per-phone FAP targets blended by Cohen–Massaro dominance, per-take articulation,
              a slow random walk of the mouth corners (``visual.py``)
  audio     — a source–filter synthesizer with coarticulated formants (``audio.py``)
  markers   — a neutral face displaced by FAP × FAPU, rigid head motion, 0.2 mm noise, short
              occlusion gaps, written as TRC in capture axes (``markers.py``)
  files     — WAV, TextGrid (phones + words), TRC, session.toml, takes.tsv, ground-truth FAPs

It is also the project's fixture factory: tests call :func:`generate_corpus` with small sizes.
"""

from avdb.corpus.demo.generate import DemoConfig, generate_corpus  # noqa: F401

__all__ = ["DemoConfig", "generate_corpus"]
