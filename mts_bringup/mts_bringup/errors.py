"""The command line's one error convention (README, "Exit statuses"), for every verb.

A verb's code raises; :func:`guarded` (or, for the ros2cli stand-ins,
``rostools.session.run_cli``, which calls it) turns what it raised into one line on stderr,
``mts VERB: message``, and the exit status:

* :class:`UsageError`: the request is wrong, nothing was done: 2;
* :class:`RunFailed`: it failed while running: 1 (the line says "the run failed");
* :class:`CliError`: a ros2cli stand-in's failure, with the status ros2cli's own verb gives
  (1 for a verb that returns its error string, 2 only where ros2cli refuses the command line);
* :class:`BatchInterrupted`: Ctrl-C in a batch, what finished kept: 130.

A leaf module, imported by cli/, experiments/, runner/ and rostools/ alike, so that none of
them imports another for its errors.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path


class CliError(Exception):
    """A failure the command reports in one line, with its exit status ``code``."""

    code = 1

    def __init__(self, message: str, code: int | None = None) -> None:
        super().__init__(message)
        if code is not None:
            self.code = code


class UsageError(CliError, ValueError):
    """Bad command-line input (exit status 2); the message names the thing."""

    code = 2


class RunFailed(CliError, RuntimeError):
    """The run could not be carried out (a node it needs failed); the message says why."""

    code = 1


class BatchInterrupted(KeyboardInterrupt):
    """Ctrl-C during a batch (mts_bringup.experiments.batch.run_batch): ``done`` of
    ``total`` results are kept (in the store)."""

    def __init__(self, done: int, total: int, store: Path | None) -> None:
        super().__init__(f"{done} of {total} runs finished")
        self.done, self.total, self.store = done, total, store


def guarded(
    verb: str,
    body: Callable[[], int | None],
    usage: tuple[type[BaseException], ...] = (),
    failed: tuple[type[BaseException], ...] = (),
) -> int:
    """``body()``'s exit status, its failures turned into one line on stderr and their
    status: a CliError its own (UsageError 2, RunFailed 1, on a line of its own after a
    progress bar), an exception of the ``usage`` types 2 and of the ``failed`` types 1 (a
    library's refusal of the verb's input, a malformed file or a value out of range; a
    file that cannot be read or written), checked in that order; a batch interrupted by
    Ctrl-C 130 (what finished is kept). ``verb`` is what the line names: ``bag play``,
    ``calibrate lut``."""
    try:
        return int(body() or 0)
    except RunFailed as e:
        print(f"\nmts {verb}: the run failed: {e}", file=sys.stderr)
        return e.code
    except CliError as e:
        print(f"mts {verb}: {e}", file=sys.stderr)
        return e.code
    except KeyboardInterrupt as e:
        if not isinstance(e, BatchInterrupted):
            raise
        kept = f"; the results are kept in {e.store}, --resume continues" if e.store else ""
        print(f"\nmts {verb}: interrupted: {e.done} of {e.total} runs finished{kept}", file=sys.stderr)
        return 130
    except BaseException as e:
        code = 2 if isinstance(e, usage) else 1 if isinstance(e, failed) else None
        if code is None:
            raise
        print(f"mts {verb}: {e}", file=sys.stderr)
        return code


def refused(verb: str, message: str) -> int:
    """A request refused before any work, where there is no body to guard: ``message`` on
    stderr as :func:`guarded` reports a UsageError, and its status (2)."""

    def refuse() -> int:
        raise UsageError(message)

    return guarded(verb, refuse)
