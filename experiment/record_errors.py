"""The errors of a results folder's records: what a command refuses, and a write that failed."""
from __future__ import annotations

from core.commands import CommandError


class RecordError(CommandError, ValueError):
    """A session's files are missing, clash or do not match; the message says which file."""


class WriteError(RecordError):
    """A record could not be written (a full or read-only disk); what was written before is intact."""
