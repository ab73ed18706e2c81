"""``python -m scenarios COMMAND``: every scenarios command, built and run in one place.

Each command is a module of :mod:`scenarios.cli` with ``add_parser(subparsers)``, which
registers the command and sets its ``run(args) -> int``. :func:`main` keeps the exit-status
contract of :mod:`scenarios.cli.contract` for all of them: a bad option value is refused by the
parser in one line, and what the library refuses while running is reported in one line too.
"""

from __future__ import annotations

import logging
import sys
import traceback
from collections.abc import Sequence

from scenarios.cli import (
    batch,
    demos,
    figures,
    msa_table,
    quickstart,
    render,
    reps,
    targeting,
    tune,
)
from scenarios.cli.contract import (
    BAD_INPUT_ERRORS,
    EPILOG,
    EXIT_INTERNAL_ERROR,
    EXIT_OK,
    EXIT_STOPPED,
    Parser,
    report_bad_input,
)

#: The command modules, in the order ``--help`` lists them.
COMMANDS = (msa_table, reps, targeting, quickstart, tune, batch, render, figures, demos)


def build_parser() -> Parser:
    """The ``python -m scenarios`` parser with every command of :data:`COMMANDS`."""
    parser = Parser(
        prog="python -m scenarios",
        description="Experiments and tools on the scenarios: tables and learning curves of the "
                    "paper's experiments, controller tuning, batches of executions, renders, "
                    "figures and demonstration files. Learning a scenario (or a folder of "
                    "demonstrations) and executing one plan is "
                    "'python -m executor run SCENARIO|DIR'.",
        epilog=EPILOG,
    )
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in COMMANDS:
        command.add_parser(subparsers).epilog = EPILOG
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` (default ``sys.argv[1:]``), run the command, return the exit status.

    Also ``--help`` and a refused option value return their status (0 and 2) instead of
    exiting, so callers and tests see one contract.
    """
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as stop:  # argparse exits after --help or a one-line error
        return EXIT_OK if stop.code is None else int(stop.code)
    logging.basicConfig(level=getattr(args, "log_level", logging.WARNING),
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        return args.run(args)
    except BAD_INPUT_ERRORS as exc:
        return report_bad_input(exc)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_STOPPED
    except Exception:  # a bug: say so with its traceback, and not with a fault's status
        traceback.print_exc()
        return EXIT_INTERNAL_ERROR
