"""``python -m avdb``: the same command line as ``avdb``."""

from avdb.cli import main

main()
