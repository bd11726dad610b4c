"""The errors a user sees: each names the file or key, the value and what is allowed. The command
line prints them without a traceback and exits with status 2."""
from __future__ import annotations


class FibreflowError(ValueError):
    """Bad input: a scene, a run directory or a file in it. Raised before any simulation starts."""


class RunFileError(FibreflowError):
    """A file fibreflow reads back from a run directory is missing, malformed or not its own."""


def shown(text: object, limit: int = 80) -> str:
    """A value from a file, safe to print: control characters (terminal escapes) escaped, long
    values cut."""
    s = str(text)
    s = "".join(c if c.isprintable() else repr(c)[1:-1] for c in s)
    return s if len(s) <= limit else s[: limit - 3] + "..."
