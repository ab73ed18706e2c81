"""What a run's ``status`` can be, and the command line's exit status for each.

``ok``
    The plan was executed to its end and the executed TCP stayed within
    ``ExecutorSettings.max_deviation_m`` of the (time-scaled) plan.
``deviated``
    Executed to its end, but further from the plan than that (the summary's ``deviation``
    says by how much, where and why).
a fault of :data:`FAULTS`
    Something stopped the arm; it was braked to rest (the `stop_*` ratios say how near its limits).
``interrupted``
    SIGINT or SIGTERM stopped the arm; it was braked to rest and the log written in full.

A run folder being written says ``incomplete``; one whose process raised says ``crashed``.
Neither is the status of a finished run.

Exit status of every ``python -m executor`` command (:func:`exit_code`): 0 ok, 1 the arm
stopped on a fault, was interrupted or deviated, 2 bad input (nothing was run), 3 an internal
error (a bug: the traceback is printed).
"""

from __future__ import annotations

FAULTS = ("unreachable", "qp_infeasible", "qp_error", "joint_limit", "nan", "shaping_error",
          "simulation_error", "collision")
OK, DEVIATED, INTERRUPTED = "ok", "deviated", "interrupted"
INCOMPLETE, CRASHED = "incomplete", "crashed"
#: Every status a finished run can have.
STATUSES = (OK, DEVIATED, *FAULTS, INTERRUPTED)

EXIT_OK, EXIT_STOPPED, EXIT_BAD_INPUT, EXIT_INTERNAL_ERROR = 0, 1, 2, 3
#: For the ``--help`` texts and the README.
EXIT_STATUS_HELP = ("Exit status: 0 ok; 1 the arm stopped on a fault, was interrupted or "
                    "deviated from the plan (the run folder is complete and says which); 2 bad "
                    "input (nothing was run); 3 internal error.")


def exit_code(status: str) -> int:
    """The command line's exit status for a run's ``status``: 0 for ``ok``, else 1."""
    return EXIT_OK if status == OK else EXIT_STOPPED


__all__ = ["CRASHED", "DEVIATED", "EXIT_BAD_INPUT", "EXIT_INTERNAL_ERROR", "EXIT_OK",
           "EXIT_STATUS_HELP", "EXIT_STOPPED", "FAULTS", "INCOMPLETE", "INTERRUPTED", "OK",
           "STATUSES", "exit_code"]
