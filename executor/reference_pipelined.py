"""The chain shaper -> QP computed in a second process, in parallel with the control loop.

The chain is open loop with respect to the plant (:mod:`executor.reference_batched`), so the
whole of it can run elsewhere. :class:`PipelinedReference` forks a worker process (lazily, at
the first tick the loop asks for, after the loop has reset the shaper and the controller) that
runs :meth:`BatchedReference._compute <executor.reference_batched.BatchedReference._compute>`
batch after batch, from tick 0 to the loop's end or a tick that raised, and sends each batch's
rows through a pipe; the loop hands them out as :class:`~executor.reference_batched.
BatchedReference` does. The worker makes the same calls in the same order on the same values,
and pickle carries floats exactly, so runs are the batched and the per-tick chains' bit for bit
(tests/test_reference_pipelined.py).

- An error the chain raises in the worker arrives at its tick as the same type with the same
  attributes (every project exception pickles, tests/test_errors_pickle.py); one that does not
  survive pickling is sent as its nearest project base class (the loop maps it to the same
  fault), or else as :class:`ReferenceWorkerError`, at that tick.
- A worker that dies or stalls is the fault ``simulation_error`` at the tick it did not deliver
  (the arm is braked), never a hang: the loop polls the pipe and the worker's liveness.
- The worker ignores SIGINT and SIGTERM (the loop brakes on them; a terminal's Ctrl-C reaches
  the whole process group), gets SIGKILL when its parent dies (``PR_SET_PDEATHSIG``), closes
  every inherited file descriptor but its pipe and 0-2 (a run folder's ``flock`` stays the
  parent's), never touches PyBullet and leaves with ``os._exit``. The pipe's buffer bounds how
  far ahead it runs. :meth:`PipelinedReference.discard` (a stop, the run's end,
  ``ControlLoop.close``) kills and reaps it; so does the collection of an abandoned chain.
- ``tick_us`` and ``qp_solve_us`` are measured in the worker, where the chain ran; the worker's
  CPU time (from ``wait4``) is :attr:`PipelinedReference.worker_cpu_s`, which the run's
  ``cpu_time_s`` adds to the loop's (:class:`executor.execution.ExecutionResult` splits it).

:func:`make_reference` chooses the loop's chain: pipelined where it is safe and pays off
(:func:`worker_unavailable` says why not), else batched. Measured in docs/design.md ("Cost").
"""

from __future__ import annotations

import contextlib
import ctypes
import fcntl
import gc
import multiprocessing
import os
import pickle
import signal
import sys
import threading
import traceback
import weakref
from multiprocessing.connection import Connection

from executor.errors import SimulationError
from executor.faults import Fault
from executor.prepare import RunSetup
from executor.reference_batched import _ERROR, BATCH_TICKS, BatchedReference, ReferenceChain

#: A run shorter than this (settle and plan ticks) computes its chain in the loop's process:
#: the fork costs the loop 2.4-3.7 ms, then copy-on-write faults; with a free core the worker
#: saves ~40 µs a tick, with none it costs (docs/design.md, "Cost").
MIN_WORKER_TICKS = 1000
#: The loop waits for a batch in polls of this long (s), checking the worker's liveness ...
POLL_S = 0.25
#: ... and gives up on a live worker that sent nothing for this many polls (a 64-tick batch
#: takes milliseconds).
STALL_POLLS = 120
#: The pipe's buffer (bytes): how far ahead the worker may run before it blocks.
PIPE_BYTES = 1 << 18
_F_SETPIPE_SZ = 1031
_SIGNALS = {signal.SIGINT, signal.SIGTERM}
_PR_SET_PDEATHSIG = 1
_ERROR_MODULES = ("executor.errors", "controllers.errors", "executor.faults")
_LIBC: list = []


class ReferenceWorkerError(SimulationError):
    """The reference worker raised something that cannot be sent to the loop (its type, message
    and traceback are in the message), or sent what the loop cannot read."""


def worker_unavailable(settings, n_ticks: int) -> str | None:
    """Why the chain cannot or should not run in a worker process, or None if it can.

    Parameters
    ----------
    settings : ExecutorSettings
    n_ticks : int
        The run's settle and plan ticks.
    """
    if not getattr(settings, "reference_worker", True):
        return "reference_worker is off"
    # The plan decides before the process does: a short run reads the same wherever it ran.
    if n_ticks < MIN_WORKER_TICKS:
        return f"{n_ticks} ticks: the fork costs more than the worker saves"
    if not hasattr(os, "fork") or not sys.platform.startswith("linux"):
        return f"no fork with PR_SET_PDEATHSIG on {sys.platform}"
    if settings.gui:
        return "a GUI run is paced to real time: nothing to gain"
    others = _other_threads()
    if others:
        return f"{others} other threads alive: forking is unsafe"
    ray = sys.modules.get("ray")
    if ray is not None and getattr(ray, "is_initialized", lambda: False)():
        return "inside a Ray process: forking is unsafe"
    if multiprocessing.parent_process() is not None:
        # A pool's workers already fill the cores: a second process per run only adds work.
        return "inside a process pool's worker: its siblings use the other cores"
    if len(os.sched_getaffinity(0)) < 2:
        return "one CPU for this process: nothing would run in parallel"
    return None


def _other_threads() -> int:
    """Python threads alive besides this one (a fork copies none, but their held locks)."""
    return threading.active_count() - 1


def make_reference(setup: RunSetup, shaper, controller, n_ticks: int, settings,
                   batch: int = BATCH_TICKS) -> ReferenceChain:
    """The loop's chain: per tick (``batch`` 0), in a worker process, or a batch ahead in the
    loop's process (where :func:`worker_unavailable` gives a reason, kept as the chain's
    ``worker_unavailable``)."""
    if not batch:
        return ReferenceChain(setup, shaper, controller)
    reason = worker_unavailable(settings, setup.n_settle + setup.reference.n_steps)
    cls = BatchedReference if reason else PipelinedReference
    chain = cls(setup, shaper, controller, n_ticks, batch)
    chain.worker_unavailable = reason
    return chain


def describe_reference(chain: ReferenceChain) -> dict:
    """The summary's ``reference``: which chain ran, its batch, the worker's CPU time (s)."""
    reason = getattr(chain, "worker_unavailable", None)
    kind = ("pipelined" if isinstance(chain, PipelinedReference) and reason is None else
            "batched" if isinstance(chain, BatchedReference) else "per_tick")
    return {"kind": kind, "batch_ticks": getattr(chain, "batch", 1),
            "worker_cpu_s": getattr(chain, "worker_cpu_s", 0.0),
            "worker_unavailable": reason}


class PipelinedReference(BatchedReference):
    """:class:`~executor.reference_batched.BatchedReference` whose batches a worker process
    computes while the loop runs (see the module docstring).

    Parameters
    ----------
    setup, shaper, controller, n_ticks, batch
        As :class:`~executor.reference_batched.BatchedReference`.

    Attributes
    ----------
    worker_cpu_s : float or None
        CPU time of the workers reaped so far (s; None if one was reaped by someone else).
    worker_pid : int or None
        The running worker's process id.
    """

    def __init__(self, setup: RunSetup, shaper, controller, n_ticks: int,
                 batch: int = BATCH_TICKS) -> None:
        self._worker: _Worker | None = None
        self._discarded = False
        #: Why the chain runs in this process after all (a failed fork), or None.
        self.worker_unavailable: str | None = None
        self.worker_cpu_s: float | None = 0.0
        super().__init__(setup, shaper, controller, n_ticks, batch)

    @property
    def worker_pid(self) -> int | None:
        """The running worker's process id."""
        return None if self._worker is None else self._worker.pid

    def reset(self, q_ref: list) -> None:
        """:meth:`BatchedReference.reset`; a running worker is stopped first."""
        self._stop_worker()
        self._discarded = False
        super().reset(q_ref)

    def discard(self) -> None:
        """:meth:`BatchedReference.discard`, and the worker killed and reaped."""
        self._stop_worker()
        self._discarded = True
        super().discard()

    def _stop_worker(self) -> None:
        worker, self._worker = self._worker, None
        if worker is not None:
            cpu = worker.stop()
            self.worker_cpu_s = (None if cpu is None or self.worker_cpu_s is None
                                 else self.worker_cpu_s + cpu)

    def _compute(self, i0: int) -> None:
        """The worker's next batch (the worker started at ``i0`` if none runs).

        Raises
        ------
        Fault
            ``simulation_error`` if the worker died or stalled before sending tick ``i0``.
        ReferenceWorkerError
            If its batch cannot be read.
        """
        if self._discarded:
            raise ValueError("the chain was discarded: reset() before handing out ticks")
        if self.worker_unavailable is None and self._worker is None:
            try:
                self._worker = _Worker(self, i0)
            except OSError as exc:  # no fork (EAGAIN, ENOMEM): the chain stays here
                self.worker_unavailable = f"fork failed: {exc}"
        if self.worker_unavailable is not None:
            BatchedReference._compute(self, i0)
            return
        start, rows = self._worker.receive(i0)
        if start != i0:
            raise ReferenceWorkerError(f"the reference worker sent tick {start}, the loop "
                                       f"asked for tick {i0}")
        self._rows, self._start, self._end = rows, i0, i0 + len(rows)

    def _serve(self, i0: int, conn: Connection) -> None:
        """In the worker: batches from tick ``i0`` to the loop's end or an error, each sent."""
        compute, i = BatchedReference._compute, i0
        while i < self.n_ticks:
            compute(self, i)
            rows = self._rows
            error = rows[-1][_ERROR]
            if error is not None:
                rows[-1] = (*rows[-1][:_ERROR], sendable(error), *rows[-1][_ERROR + 1:])
            conn.send_bytes(pickle.dumps((i, rows), pickle.HIGHEST_PROTOCOL))
            if error is not None:
                return
            i = self._end


def sendable(exc: BaseException) -> BaseException:
    """``exc`` if it survives pickling as itself, else its nearest project base class with its
    type and message in the message (else :class:`ReferenceWorkerError`)."""
    try:
        back = pickle.loads(pickle.dumps(exc, pickle.HIGHEST_PROTOCOL))
        if type(back) is type(exc) and str(back) == str(exc):
            return exc
        why = "it does not come back from pickle as itself"
    except Exception as failure:  # whatever pickle raises on it
        why = f"{type(failure).__name__}: {failure}"
    name = f"{type(exc).__module__}.{type(exc).__qualname__}"
    trace = "".join(traceback.format_exception(exc)).rstrip()
    text = (f"{name}: {exc} (raised by the chain in the reference worker, which cannot send "
            f"it: {why})\n{trace}")
    for cls in type(exc).__mro__[1:]:
        if cls.__module__ in _ERROR_MODULES:
            with contextlib.suppress(Exception):
                substitute = cls(text)
                if type(pickle.loads(pickle.dumps(substitute))) is cls:
                    return substitute
    return ReferenceWorkerError(text)


class _Worker:
    """One forked worker: its pid and the pipe's read end, in the loop's process."""

    def __init__(self, chain: PipelinedReference, i0: int) -> None:
        libc = _libc()
        parent = os.getpid()
        read_fd, write_fd = os.pipe()
        with contextlib.suppress(OSError):  # ~20 batches of ~11 kB: the worker's lead
            fcntl.fcntl(write_fd, _F_SETPIPE_SZ, PIPE_BYTES)
        # Blocked across the fork: the child ignores both before any can reach it, and a
        # KeyboardInterrupt here comes after the worker is known to its finalizer.
        mask = signal.pthread_sigmask(signal.SIG_BLOCK, _SIGNALS)
        pid = -1
        try:
            pid = os.fork()
            if pid == 0:  # the worker: never returns
                _child(chain, i0, write_fd, parent, libc)
            self.pid, self.conn = pid, Connection(read_fd, writable=False)
            self._finalizer = weakref.finalize(chain, _kill, pid, parent, True)
        finally:
            os.close(write_fd)
            if pid < 0:
                os.close(read_fd)
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)

    def receive(self, i0: int) -> tuple:
        """The next batch ``(first tick, rows)``, waiting while the worker lives."""
        conn, idle = self.conn, 0
        while not conn.poll(POLL_S):
            if self._exited() and not conn.poll(0):  # nothing more can come
                self._died(i0, self._how)
            idle += 1
            if idle >= STALL_POLLS:
                _kill(self.pid, os.getpid())
                self._died(i0, f"sent nothing for {idle * POLL_S:g} s (killed)")
        try:
            data = conn.recv_bytes()
        except (EOFError, OSError):  # its end of the pipe closed: it is ending
            _kill(self.pid, os.getpid())
            self._exited(block=True)
            self._died(i0, self._how)
        try:
            return pickle.loads(data)
        except Exception as exc:
            raise ReferenceWorkerError(f"tick {i0}: the reference worker's batch cannot be "
                                       f"read ({type(exc).__name__}: {exc})") from exc

    def _died(self, i0: int, how: str):
        raise Fault("simulation_error", f"the reference worker (pid {self.pid}) {how} before "
                    f"tick {i0}: the chain shaper -> QP stopped, braking", i0,
                    {"reference_worker": how})

    _how, _cpu, _reaped = "ended", None, False

    def _exited(self, block: bool = False) -> bool:
        """Whether the worker has ended (reaped now if so: its status and CPU time kept)."""
        if self._reaped:
            return True
        try:
            pid, status, usage = os.wait4(self.pid, 0 if block else os.WNOHANG)
        except ChildProcessError:  # reaped elsewhere (SIGCHLD ignored): no CPU time
            self._reaped, self._how = True, "vanished"
            return True
        if pid == 0:
            return False
        self._reaped, self._cpu = True, usage.ru_utime + usage.ru_stime
        self._how = (f"was killed by {signal.Signals(os.WTERMSIG(status)).name}"
                     if os.WIFSIGNALED(status) else f"exited with status "
                     f"{os.waitstatus_to_exitcode(status)}")
        return True

    def stop(self) -> float | None:
        """Kill and reap the worker, close the pipe; its CPU time (s), None if unknown."""
        self._finalizer.detach()
        if not self._reaped:
            _kill(self.pid, os.getpid())
            self._exited(block=True)
        self.conn.close()
        return self._cpu


def _kill(pid: int, owner: int, reap: bool = False) -> None:
    """SIGKILL the worker ``pid`` (only from the process that forked it, ``owner``), and reap
    it if asked (a chain collected without :meth:`~PipelinedReference.discard`)."""
    if os.getpid() != owner:
        return
    with contextlib.suppress(ProcessLookupError):
        os.kill(pid, signal.SIGKILL)
    if reap:
        with contextlib.suppress(ChildProcessError):
            os.waitpid(pid, 0)


def _libc():
    """libc (loaded in the loop's process: no dlopen after the fork), or None."""
    if not _LIBC:
        try:
            _LIBC.append(ctypes.CDLL(None, use_errno=True))
        except OSError:
            _LIBC.append(None)
    return _LIBC[0]


def _child(chain: PipelinedReference, i0: int, write_fd: int, parent: int, libc) -> None:
    """The worker's life: signals, parent death, descriptors, then the batches; ``_exit``."""
    code = 1
    try:
        for s in _SIGNALS:
            signal.signal(s, signal.SIG_IGN)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, _SIGNALS)
        if libc is not None:
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        if os.getppid() != parent:  # the parent died before prctl
            os._exit(code)
        keep = {0, 1, 2, write_fd}
        for fd in [int(name) for name in os.listdir("/proc/self/fd")]:
            if fd not in keep:
                with contextlib.suppress(OSError):
                    os.close(fd)
        # The parent's objects are never collected here (their finalizers are the parent's).
        gc.freeze()
        chain._serve(i0, Connection(write_fd, readable=False))
        code = 0
    except BrokenPipeError:  # the loop stopped reading: nothing to report
        pass
    except BaseException:
        with contextlib.suppress(BaseException):
            traceback.print_exc()
    finally:
        os._exit(code)


__all__ = ["MIN_WORKER_TICKS", "PipelinedReference", "ReferenceWorkerError",
           "describe_reference", "make_reference", "sendable", "worker_unavailable"]
