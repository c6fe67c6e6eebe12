"""The error of a set that cannot be built as asked (below the build and its computing, which
both raise it)."""
from __future__ import annotations

from core.commands import CommandError


class BuildError(CommandError, RuntimeError):
    """A set cannot be built as asked (the message says why and what to do)."""
