"""The exit-status contract of every command line of the project, kept in one place.

The codes and the status → code mapping are the executor's (:mod:`executor.status`), so
``python -m scenarios`` and ``python -m executor`` keep one contract:

====  ==================================================================================
0     done (for commands that execute plans: every arm reached the end of its plan, status
      ``ok``)
1     an arm stopped on a fault, deviated from its plan, crashed or was interrupted
      (``batch``; ``python -m executor run``); the outputs are complete and say which
2     bad input: an unknown or malformed option value, a missing or unreadable file, a value
      the library refuses, a folder that holds foreign files or that another process writes
      (one line on stderr, no traceback)
3     an internal error: a bug, its traceback printed (as ``python -m executor``)
====  ==================================================================================

SIGINT during a ``batch`` brakes the running executions (status ``interrupted``), writes the
table and exits 1, with every backend; ``tune`` fails the interrupted trials, writes its report
of the trials so far and exits 1; elsewhere (the other experiments' executions included:
:class:`scenarios.batch.runner.BatchInterrupted`) it ends the command with exit status 1 and
``interrupted`` on stderr.

Experiments (``msa-table``, ``reps``, ``tune``) count their faulted rollouts in their tables: a
fault there is a result, so they exit 0 once the outputs are written.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterable
from typing import NoReturn

from executor.errors import ExecutorError
from executor.status import (
    EXIT_BAD_INPUT,
    EXIT_INTERNAL_ERROR,
    EXIT_OK,
    EXIT_STOPPED,
    exit_code,
)
from model import ModelError
from scenarios.errors import ScenarioError

#: Kept for callers of the earlier name: :data:`executor.status.EXIT_STOPPED`.
EXIT_FAULT = EXIT_STOPPED
__all__ = ["BAD_INPUT_ERRORS", "EPILOG", "EXIT_BAD_INPUT", "EXIT_FAULT", "EXIT_INTERNAL_ERROR",
           "EXIT_OK", "EXIT_STOPPED", "Parser", "batch_exit_code", "report_bad_input"]

#: What a command's library call raises on bad input: reported in one line, exit status 2.
#: ``OSError`` covers paths the user gave that cannot be read or written.
BAD_INPUT_ERRORS: tuple[type[BaseException], ...] = (ScenarioError, ModelError, ExecutorError,
                                                     OSError)

EPILOG = ("Exit status: 0 ok; 1 an arm stopped on a fault, deviated, crashed or was "
          "interrupted (batch: the outputs are written and say which), or the command was "
          "interrupted; 2 bad input (one line on stderr, nothing run); 3 internal error (a bug: "
          "the traceback is printed). Experiments count faulted rollouts in their tables and "
          "exit 0.")


def batch_exit_code(statuses: Iterable[str]) -> int:
    """0 if every status is ``ok``, else 1 (:func:`executor.status.exit_code` of the worst)."""
    return max((exit_code(s) for s in statuses), default=EXIT_OK)


class Parser(argparse.ArgumentParser):
    """An :class:`argparse.ArgumentParser` whose errors are one line and exit status 2.

    argparse prints the whole usage before the error; on a long command line that buries the
    one line that matters, so the message names the option and points to ``--help`` instead.
    Sub-parsers made by :meth:`add_subparsers` are of this class too.
    """

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def report_bad_input(exc: BaseException) -> int:
    """Print ``exc`` as one ``error:`` line on stderr; the bad-input exit status."""
    message = " ".join(str(exc).split()) or type(exc).__name__
    print(f"error: {message}", file=sys.stderr)
    return EXIT_BAD_INPUT
