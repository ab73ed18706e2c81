"""Processes seen through /proc: the children of this process, the members of a group."""

from __future__ import annotations

import os
from pathlib import Path


def _stats() -> list[tuple[int, str, int, int]]:
    """``(pid, state, ppid, pgrp)`` of every process readable in /proc."""
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            text = (entry / "stat").read_text()
        except OSError:  # ended meanwhile
            continue
        # "pid (comm) state ppid pgrp ...": comm may hold spaces and parentheses.
        fields = text[text.rindex(")") + 2:].split()
        out.append((int(entry.name), fields[0], int(fields[1]), int(fields[2])))
    return out


def _cmdline(pid: int | str) -> bytes | None:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return None


def worker_processes() -> list[tuple[int, str]]:
    """``(pid, state)`` of every child of this process that is a fork of it (its command line,
    not exec'd: not a process pool's worker an earlier test left running), and every zombie
    child (whose command line is gone)."""
    me, own = os.getpid(), _cmdline("self")
    return [(pid, state) for pid, state, ppid, _ in _stats()
            if ppid == me and (state == "Z" or _cmdline(pid) == own)]


def group_processes(pgrp: int, alive_only: bool = True) -> list[tuple[int, str]]:
    """``(pid, state)`` of the members of process group ``pgrp`` (zombies left out if
    ``alive_only``: an orphan's zombie waits on an init that may not reap)."""
    return [(pid, state) for pid, state, _, group in _stats()
            if group == pgrp and not (alive_only and state in "ZX")]


def without_other_threads(monkeypatch) -> None:
    """Let the reference worker fork although earlier tests of this process left threads
    behind (a progress bar's monitor, idle): for tests of the worker, not of that check."""
    import executor.reference_pipelined as reference_pipelined

    monkeypatch.setattr(reference_pipelined, "_other_threads", lambda: 0)
