"""The project's own exceptions. The CLI prints ``str(error)`` as one line and exits 1."""

from __future__ import annotations


class AvdbError(Exception):
    """Base of every error a user can cause and fix."""


class InputError(AvdbError):
    """A file that cannot be used as it is.

    ``path`` names the file, ``where`` the place inside it (tier, interval, marker, frame),
    ``fix`` what would make it work.
    """

    def __init__(self, path, problem: str, *, where: str | None = None, fix: str | None = None):
        self.path = str(path)
        self.problem = problem
        self.where = where
        self.fix = fix
        msg = f"{self.path}"
        if where:
            msg += f" ({where})"
        msg += f": {problem}"
        if fix:
            msg += f" — {fix}"
        super().__init__(msg)

    def __reduce__(self):   # picklable (errors raised in worker processes reach the importer intact)
        return _input_error, (self.path, self.problem, self.where, self.fix)


def _input_error(path, problem, where, fix) -> InputError:
    return InputError(path, problem, where=where, fix=fix)


class StoreError(AvdbError):
    """The store cannot be opened or does not hold what the command needs."""


class StoreBusy(StoreError):
    """Another process holds the store's write lock."""


class ConfigError(AvdbError):
    """An unknown or invalid configuration key or value. ``key`` names the field when one value is
    out of range, and ``problem`` says what it must be (a command names its own option with them)."""

    def __init__(self, message: str, *, key: str | None = None, problem: str | None = None):
        super().__init__(message)
        self.key, self.problem = key, problem
