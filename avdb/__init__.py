"""avdb: speech-driven face animation by audio-visual unit selection.

Data flows one way: files -> ``corpus`` (parse + validate) -> ``featurize`` (numpy)
-> ``store`` (DuckDB) -> ``select`` (unit selection) -> ``store`` -> ``evaluate``
-> ``reports``. The library is usable without the CLI (``avdb.cli`` is a thin layer).
"""

__version__ = "0.1.0"
