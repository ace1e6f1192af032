"""Named schema migrations, applied in order, each in one transaction with its bookkeeping row.

A store records every migration it has run in ``schema_version``. To change the schema: add a
column in :mod:`avdb.store.schema` and append ``(version, name, sql)`` here; the schema's version
(``SCHEMA_VERSION``, :data:`LATEST`) is the last one of this list. A failing migration rolls back
and stays pending.
"""

from __future__ import annotations

# (version reached, name, SQL statements). Version 1 is the initial schema (created from
# ``schema.metadata``), so the list of upgrades starts at 2.
MIGRATIONS: list[tuple[int, str, list[str]]] = [
    (2, "aligner_models", ["CREATE TABLE IF NOT EXISTS aligner_models (name VARCHAR PRIMARY KEY, "
                           "created_at TIMESTAMP NOT NULL, config_json VARCHAR NOT NULL, "
                           "summary_json VARCHAR NOT NULL, model BLOB NOT NULL)"]),
    (3, "v3_issue18_run_kind_perceptual_tuned", [
        "ALTER TABLE synth_runs ADD COLUMN IF NOT EXISTS kind VARCHAR DEFAULT 'user'",
        "UPDATE synth_runs SET kind = 'user' WHERE kind IS NULL",
        # runs stored before kinds existed: sweeps and ablations had these names (no longer used)
        "UPDATE synth_runs SET kind = 'sweep' WHERE name LIKE 'sweep-%'",
        "UPDATE synth_runs SET kind = 'ablation' WHERE name LIKE 'ablation-%'",
        "CREATE TABLE IF NOT EXISTS perceptual (run_id INTEGER NOT NULL, split VARCHAR NOT NULL, "
        "method VARCHAR NOT NULL, bilabial_closure DOUBLE, bilabial_phones INTEGER, lag_frames INTEGER, "
        "cc_at_lag DOUBLE)",
        "CREATE TABLE IF NOT EXISTS tuned_configs (method VARCHAR PRIMARY KEY, config_json VARCHAR NOT NULL, "
        "search_json VARCHAR NOT NULL, state VARCHAR NOT NULL, tuned_at TIMESTAMP NOT NULL)"]),
    (4, "v4_issue17_phone_source", ["ALTER TABLE phones ADD COLUMN IF NOT EXISTS source VARCHAR DEFAULT 'textgrid'"]),
    # issue 27: each chosen unit's running total cost (units stored before it have none: NULL)
    (5, "v5_issue27_running_cost", ["ALTER TABLE synth_units ADD COLUMN IF NOT EXISTS running_cost DOUBLE"]),
    # issue 25: every perceptual measure of an evaluated method, as JSON (rows stored before it: NULL)
    (6, "v6_issue25_perceptual_measures", ["ALTER TABLE perceptual ADD COLUMN IF NOT EXISTS measures_json VARCHAR"]),
]

# The schema version of a store this avdb creates or migrates to.
LATEST: int = max(v for v, _, _ in MIGRATIONS)
