"""The store's schema, defined once (SQLAlchemy Core). Table and column names are public.

Users query the store directly with DuckDB SQL, so names follow DESIGN.md §2. Columns may be
added (with a migration in :mod:`avdb.store.migrations`, whose last version is this schema's), never
renamed.
"""

from __future__ import annotations

import sqlalchemy as sa

from avdb.config import FAP_COLUMNS, MFCC_COLUMNS
from avdb.store.migrations import LATEST

SCHEMA_VERSION = LATEST      # the last migration's version: the schema below is the migrated one

metadata = sa.MetaData()

schema_version = sa.Table(
    "schema_version", metadata,
    sa.Column("version", sa.Integer, nullable=False),
    sa.Column("migration", sa.String, nullable=False),
    sa.Column("applied_at", sa.DateTime, nullable=False),
)

speakers = sa.Table(
    "speakers", metadata,
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=False),
    sa.Column("name", sa.String, nullable=False, unique=True),
)

sessions = sa.Table(
    "sessions", metadata,
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=False),
    sa.Column("speaker_id", sa.Integer, nullable=False),
    sa.Column("name", sa.String, nullable=False, unique=True),
    sa.Column("source_path", sa.String, nullable=False),
    sa.Column("format", sa.String, nullable=False),
    sa.Column("mocap_rate", sa.Double, nullable=False),
    sa.Column("fapu_mns", sa.Double), sa.Column("fapu_mw", sa.Double),
    sa.Column("fapu_ens", sa.Double), sa.Column("fapu_es", sa.Double),
    sa.Column("fapu_source", sa.String, nullable=False),
    sa.Column("neutral_json", sa.String, nullable=False),   # neutral FDP positions, MPEG-4 axes, mm
    sa.Column("config_json", sa.String, nullable=False),    # session.toml as parsed
    sa.Column("imported_at", sa.DateTime, nullable=False),
    sa.Column("content_hash", sa.String, nullable=False),
)

sentences = sa.Table(
    "sentences", metadata,
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=False),
    sa.Column("code", sa.String, nullable=False, unique=True),
    sa.Column("text", sa.String),
)

takes = sa.Table(
    "takes", metadata,
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=False),
    sa.Column("session_id", sa.Integer, nullable=False),
    sa.Column("sentence_id", sa.Integer),
    sa.Column("repetition", sa.Integer),
    sa.Column("name", sa.String, nullable=False),
    sa.Column("split", sa.String, nullable=False, server_default="none"),
    sa.Column("duration_s", sa.Double, nullable=False),
    sa.Column("audio_path", sa.String, nullable=False),
    sa.Column("sample_rate", sa.Integer, nullable=False),
    sa.Column("content_hash", sa.String, nullable=False),
    sa.Column("gaps_filled", sa.Integer, nullable=False, server_default="0"),
)

phones = sa.Table(
    "phones", metadata,
    sa.Column("take_id", sa.Integer, nullable=False),
    sa.Column("idx", sa.Integer, nullable=False),
    sa.Column("label", sa.String, nullable=False),
    sa.Column("phone", sa.String, nullable=False),
    sa.Column("phone_class", sa.String, nullable=False),
    sa.Column("is_vowel", sa.Boolean, nullable=False),
    sa.Column("start_s", sa.Double, nullable=False),
    sa.Column("end_s", sa.Double, nullable=False),
    # Version 4 (issue 17): 'textgrid' = imported labels, 'aligned' = labelled by avdb (import --align).
    sa.Column("source", sa.String, server_default="textgrid"),
)

words = sa.Table(
    "words", metadata,
    sa.Column("take_id", sa.Integer, nullable=False),
    sa.Column("idx", sa.Integer, nullable=False),
    sa.Column("label", sa.String, nullable=False),
    sa.Column("start_s", sa.Double, nullable=False),
    sa.Column("end_s", sa.Double, nullable=False),
)

mfcc_frames = sa.Table(
    "mfcc_frames", metadata,
    sa.Column("take_id", sa.Integer, nullable=False),
    sa.Column("frame", sa.Integer, nullable=False),
    sa.Column("t_s", sa.Double, nullable=False),
    *[sa.Column(c, sa.REAL, nullable=False) for c in MFCC_COLUMNS],
)

fap_frames = sa.Table(
    "fap_frames", metadata,
    sa.Column("take_id", sa.Integer, nullable=False),
    sa.Column("frame", sa.Integer, nullable=False),
    sa.Column("t_s", sa.Double, nullable=False),
    *[sa.Column(c, sa.REAL) for c in FAP_COLUMNS],
)

# Derived by featurize. acoustic: 48 values (3 thirds x c1..c16, cepstral-mean subtracted,
# not yet std-normalised); fap_first / fap_last: 15 values (NaN where the FAP is not captured).
units = sa.Table(
    "units", metadata,
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=False),
    sa.Column("take_id", sa.Integer, nullable=False),
    sa.Column("idx", sa.Integer, nullable=False),
    sa.Column("phone", sa.String, nullable=False),
    sa.Column("phone_class", sa.String, nullable=False),
    sa.Column("is_vowel", sa.Boolean, nullable=False),
    sa.Column("prev_phone", sa.String), sa.Column("next_phone", sa.String),
    sa.Column("prev2_phone", sa.String), sa.Column("next2_phone", sa.String),
    sa.Column("prev_class", sa.String), sa.Column("next_class", sa.String),
    sa.Column("start_s", sa.Double, nullable=False),
    sa.Column("end_s", sa.Double, nullable=False),
    sa.Column("acoustic", sa.ARRAY(sa.REAL), nullable=False),
    sa.Column("fap_first", sa.ARRAY(sa.REAL), nullable=False),
    sa.Column("fap_last", sa.ARRAY(sa.REAL), nullable=False),
)

synth_runs = sa.Table(
    "synth_runs", metadata,
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=False),
    sa.Column("name", sa.String, nullable=False, unique=True),
    sa.Column("split", sa.String),
    sa.Column("config_json", sa.String, nullable=False),
    sa.Column("log_json", sa.String, nullable=False, server_default="{}"),
    sa.Column("created_at", sa.DateTime, nullable=False),
    # version 3: 'user' | 'sweep' | 'ablation' | 'tune' (only 'user' runs are ever the default run)
    sa.Column("kind", sa.String, server_default="user"),
)

synth_units = sa.Table(
    "synth_units", metadata,
    sa.Column("run_id", sa.Integer, nullable=False),
    sa.Column("take_id", sa.Integer, nullable=False),
    sa.Column("target_idx", sa.Integer, nullable=False),
    sa.Column("unit_id", sa.Integer, nullable=False),
    sa.Column("target_cost", sa.Double, nullable=False),
    sa.Column("join_cost", sa.Double, nullable=False),
    sa.Column("backoff", sa.Integer, nullable=False, server_default="0"),
    sa.Column("start_s", sa.Double), sa.Column("end_s", sa.Double),
    # Version 5 (issue 27): the path's total cost up to and including this unit (target + join costs)
    sa.Column("running_cost", sa.Double),
)

synth_frames = sa.Table(
    "synth_frames", metadata,
    sa.Column("run_id", sa.Integer, nullable=False),
    sa.Column("take_id", sa.Integer, nullable=False),
    sa.Column("frame", sa.Integer, nullable=False),
    sa.Column("t_s", sa.Double, nullable=False),
    *[sa.Column(c, sa.REAL) for c in FAP_COLUMNS],
)

evaluations = sa.Table(
    "evaluations", metadata,
    sa.Column("run_id", sa.Integer, nullable=False),
    sa.Column("split", sa.String, nullable=False),
    sa.Column("method", sa.String, nullable=False),
    sa.Column("fap", sa.String, nullable=False),   # "3" … "60", or "mean"
    sa.Column("cc", sa.Double),
    sa.Column("rmse", sa.Double),
    sa.Column("frames", sa.Integer, nullable=False),
    sa.Column("cc_take_mean", sa.Double),
)

imports = sa.Table(
    "imports", metadata,
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=False),
    sa.Column("path", sa.String, nullable=False),
    sa.Column("content_hash", sa.String),
    sa.Column("status", sa.String, nullable=False),   # imported | unchanged | replaced | failed
    sa.Column("message", sa.String, nullable=False),
    sa.Column("at", sa.DateTime, nullable=False, quote=True),  # a DuckDB keyword: write "at"
)

# Small key/value cache for derived statistics (cost medians, MFCC std) with the state they
# were computed from; cleared whenever splits or features change.
stats_cache = sa.Table(
    "stats_cache", metadata,
    sa.Column("key", sa.String, primary_key=True),
    sa.Column("state", sa.String, nullable=False),
    sa.Column("value_json", sa.String, nullable=False),
)

# Version 2: trained phone aligners (``avdb train-aligner``), the model as an npz blob.
aligner_models = sa.Table(
    "aligner_models", metadata,
    sa.Column("name", sa.String, primary_key=True),
    sa.Column("created_at", sa.DateTime, nullable=False),
    sa.Column("config_json", sa.String, nullable=False),
    sa.Column("summary_json", sa.String, nullable=False),
    sa.Column("model", sa.LargeBinary, nullable=False),
)

# Version 3 (issue 18): perceptual measures of each evaluated method, and tuned method defaults.
perceptual = sa.Table(
    "perceptual", metadata,
    sa.Column("run_id", sa.Integer, nullable=False),
    sa.Column("split", sa.String, nullable=False),
    sa.Column("method", sa.String, nullable=False),    # "run" or a baseline
    sa.Column("bilabial_closure", sa.Double),          # share of /p b m/ phones closed (0…1)
    sa.Column("bilabial_phones", sa.Integer),
    sa.Column("lag_frames", sa.Integer),
    sa.Column("cc_at_lag", sa.Double),
    sa.Column("measures_json", sa.String),             # every measure (issue 25: labiodental, rounding, …)
)

# ``avdb tune``: a method's configuration chosen on the validation split (the store's default).
tuned_configs = sa.Table(
    "tuned_configs", metadata,
    sa.Column("method", sa.String, primary_key=True),
    sa.Column("config_json", sa.String, nullable=False),
    sa.Column("search_json", sa.String, nullable=False),   # every point tried, in order
    sa.Column("state", sa.String, nullable=False),         # training split it was tuned on
    sa.Column("tuned_at", sa.DateTime, nullable=False),
)
