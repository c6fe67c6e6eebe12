"""What every command line of this package shares: one base error type (CommandError: every
refusal of bad input or of an unsafe action, in every package, ends a command with one line
`error: ...` and exit status 2), and a kill (SIGTERM: a scheduler, a closed terminal, `kill`) is an
interrupt like Ctrl-C, so the same clean-up runs (temporary files removed, a session marked aborted
with its end time), and either ends the command with one line."""
from __future__ import annotations

import signal
import sys
import threading
import warnings
from collections.abc import Callable


class CommandError(Exception):
    """The base of every error a command reports as one line: the message names the file, line or
    field and what was expected. Each package's errors derive from it (BVHError, ProtocolError,
    RecordError, ...)."""


def cannot_write(err: OSError, where=None) -> str:
    """What a failed write says: the file (or `where`, the folder being written) and the system's reason."""
    return f"cannot write {err.filename or where or 'a file'}: {err.strerror or err}"


def report(err: Exception, *, where=None, kept: str = "") -> int:
    """Print the one line a command ends with when it refuses (a CommandError, or a ValueError of an option)
    or cannot write (an OSError: the file, or `where`, and what is still whole, `kept`); return its exit
    status (2)."""
    if isinstance(err, OSError):
        print(f"error: {cannot_write(err, where)}" + (f"; {kept}" if kept else ""), file=sys.stderr)
    else:
        print(f"error: {err}", file=sys.stderr)
    return 2


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the program was, as Ctrl-C raises KeyboardInterrupt."""


def _raise(signum, frame):
    raise Terminated()


def handle_signals() -> None:
    """From now on SIGTERM raises Terminated and Ctrl-C KeyboardInterrupt in the main thread (a no-op
    elsewhere). Ctrl-C's handler is set too: a process started in the background by a script, or by
    a test runner's worker, inherits SIGINT ignored, and Python then leaves it ignored."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _raise)
        signal.signal(signal.SIGINT, signal.default_int_handler)


def interrupted(err: KeyboardInterrupt, kept: str) -> int:
    """Print the one line an interrupted command ends with (what it kept) and return its exit
    status: 143 for SIGTERM, 130 for Ctrl-C, as a shell reports them."""
    how = "terminated (SIGTERM)" if isinstance(err, Terminated) else "interrupted (Ctrl-C)"
    print(f"{how}: {kept}", file=sys.stderr)
    return 143 if isinstance(err, Terminated) else 130


def plain_warnings() -> None:
    """From now on a warning prints as one line, `warning: ...` (a command's user needs what was
    skipped and why, not the install path and source line Python adds)."""
    warnings.showwarning = lambda message, category, filename, lineno, file=None, line=None: print(
        f"warning: {message}", file=sys.stderr if file is None else file)


def run(body: Callable[[list[str] | None], int], argv: list[str] | None, kept: str) -> int:
    """A command's main: body(argv) with SIGTERM handled and warnings printed plainly, ended by an
    interrupt with the one line that says what it kept (`kept`), or by a CommandError the body did
    not report with its line."""
    handle_signals()
    plain_warnings()
    try:
        return body(argv)
    except KeyboardInterrupt as err:
        return interrupted(err, kept)
    except CommandError as err:
        return report(err)
