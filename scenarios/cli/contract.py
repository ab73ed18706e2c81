"""The exit-status contract of every command line of the project, kept in one place.

====  ==================================================================================
0     done (for commands that execute plans: every arm reached the end of its plan)
1     an arm stopped on a fault (``batch``, ``python -m executor run``); the outputs are
      complete and say which fault
2     bad input: an unknown or malformed option value, a missing or unreadable file, a value
      the library refuses (one line on stderr, no traceback)
====  ==================================================================================

Experiments (``msa-table``, ``reps``, ``tune``) count their faulted rollouts in their tables: a
fault there is a result, so they exit 0 once the outputs are written.
"""

from __future__ import annotations

import argparse
import sys
from typing import NoReturn

from executor.errors import ExecutorError
from model import ModelError
from scenarios.errors import ScenarioError

EXIT_OK, EXIT_FAULT, EXIT_BAD_INPUT = 0, 1, 2

#: What a command's library call raises on bad input: reported in one line, exit status 2.
#: ``OSError`` covers paths the user gave that cannot be read or written.
BAD_INPUT_ERRORS: tuple[type[BaseException], ...] = (ScenarioError, ModelError, ExecutorError,
                                                     OSError)

EPILOG = ("Exit status: 0 ok, 1 an arm stopped on a fault (batch), 2 bad input (one line on "
          "stderr). Experiments count faulted rollouts in their tables and exit 0.")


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
