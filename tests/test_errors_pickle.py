"""Every exception class of the executor and the controllers comes back from pickle as itself:
its type, arguments, message and attributes (an error raised in the reference worker process
crosses a pipe, executor.reference_pipelined)."""

from __future__ import annotations

import inspect
import pickle

import pytest

import controllers.errors as controller_errors
import executor.errors as executor_errors
import executor.faults as faults
import executor.reference_pipelined as reference_pipelined

MODULES = (executor_errors, controller_errors, faults, reference_pipelined)
# What each constructor takes, by parameter name: every class's own signature is filled in.
VALUES = {"message": "tracking error 21.3 mm > 20 mm", "kind": "unreachable", "tick": 4321,
          "detail": {"joint": 3, "limit_rad": 2.8973, "contact": False}}


def _classes():
    return [value for module in MODULES for value in vars(module).values()
            if isinstance(value, type) and issubclass(value, BaseException)
            and value.__module__ == module.__name__]


def _instance(cls):
    """``cls`` built from its signature: positional arguments by name, else one message."""
    try:
        parameters = [p for p in inspect.signature(cls).parameters.values()
                      if p.kind is p.POSITIONAL_OR_KEYWORD]
    except ValueError:  # a builtin exception's own constructor has no signature to read
        parameters = []
    if not parameters:  # BaseException's (*args, **kwargs)
        return cls(VALUES["message"])
    return cls(*(VALUES[p.name] for p in parameters))


def test_every_project_exception_class_is_found():
    names = {cls.__name__ for cls in _classes()}
    assert {"ExecutorError", "RunFolderBusyError", "ShapingError", "ControllerError",
            "QPInfeasibleError", "UnreachableTargetError", "Fault",
            "ReferenceWorkerError"} <= names
    assert len(names) == 15


@pytest.mark.parametrize("cls", _classes(), ids=lambda c: c.__name__)
def test_an_exception_comes_back_from_pickle_as_itself(cls):
    exc = _instance(cls)
    exc.note_tick = 17  # set after construction: state, not arguments
    for protocol in range(pickle.HIGHEST_PROTOCOL + 1):
        back = pickle.loads(pickle.dumps(exc, protocol))
        assert type(back) is cls
        assert (back.args, str(back), vars(back)) == (exc.args, str(exc), vars(exc))
        assert back.note_tick == 17
        if cls is faults.Fault:
            assert (back.kind, back.message, back.tick, back.detail) == (
                "unreachable", VALUES["message"], 4321, VALUES["detail"])
