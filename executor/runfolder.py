"""Run folders that never lose or mix data: staged in a sibling, swapped in when complete.

The protocol (docs/design.md, "Executor: run folders"), for a target folder ``DIR``:

1. **Lock.** ``DIR``'s lock file (``.DIR.lock`` beside it) is taken with ``flock``, without
   waiting: a second writer is refused (:class:`~executor.errors.RunFolderBusyError`). The
   kernel releases the lock of a killed process.
2. **Check.** ``DIR`` must not be a file; if it holds anything, it must be a complete earlier
   run: every file listed, with its size, in its manifest ``.run-manifest.json``. Otherwise
   (a user's files, a folder of another tool, an edited run) it is refused
   (:class:`~executor.errors.RunFolderError`) unless ``overwrite``.
3. **Stage.** Everything is written into the sibling ``DIR.incomplete``, created fresh, whose
   manifest says ``"complete": false`` from the start. A stale one left by a killed run is
   removed first (the lock proves its writer is gone).
4. **Commit.** The manifest is rewritten with every file and ``"complete": true``, then the
   staged folder replaces ``DIR`` wholesale in one ``renameat2(RENAME_EXCHANGE)`` (two renames
   where the kernel lacks it), and the old contents are deleted. Nothing is ever merged.

A run killed at any point therefore leaves the previous ``DIR`` intact and its own partial
output in ``DIR.incomplete`` (marked incomplete), which the next run on ``DIR`` removes.

The API is :func:`open_run_folder` (or :class:`RunFolder` as a context manager: commit on
success, leave the staged folder on an exception) and :func:`amend_run_folder` to add files to a
committed folder. It knows nothing of what a run writes, so batch folders use it as well.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import json
import logging
import os
import shutil
import time
from collections.abc import Iterator
from pathlib import Path
from types import TracebackType

from executor.errors import RunFolderBusyError, RunFolderError

MANIFEST = ".run-manifest.json"
STAGING_SUFFIX = ".incomplete"
_REPLACED_SUFFIX = ".replaced"
_AT_FDCWD = -100
_RENAME_EXCHANGE = 2
logger = logging.getLogger(__name__)


class RunFolder:
    """A run folder being written: locked, staged in a fresh sibling, swapped in on commit.

    Parameters
    ----------
    target : str or pathlib.Path
        The folder to (re)write; parents are created.
    overwrite : bool
        Replace ``target`` wholesale even if it holds files no earlier run wrote.
    writer : str
        Recorded in the manifest (``"executor"``, a batch runner's name).

    Attributes
    ----------
    target : pathlib.Path
        Where the folder ends up.
    path : pathlib.Path
        Where to write while it is open (``target`` + ``.incomplete``).
    committed : bool

    Raises
    ------
    RunFolderError
        If ``target`` is a file, holds foreign files (and not ``overwrite``), or cannot be
        created.
    RunFolderBusyError
        If another process holds ``target``'s lock.
    """

    def __init__(self, target: str | Path, *, overwrite: bool = False,
                 writer: str = "executor") -> None:
        self.target = Path(target).absolute()
        self.path = staging_path(self.target)
        self.overwrite = bool(overwrite)
        self.writer = writer
        self.committed = False
        if self.target.exists() and not self.target.is_dir():
            raise RunFolderError(f"{target}: is a file, not a run folder; choose a folder path")
        try:
            self.target.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise RunFolderError(f"{target}: cannot create its parent folder ({exc})") from exc
        self._lock = _Lock(self.target)
        try:
            _recover(self.target)
            self._check_target()
            self._fresh_staging()
        except BaseException:
            self._lock.release()
            raise

    # -- context manager ---------------------------------------------------------------------

    def __enter__(self) -> RunFolder:
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self.committed or not self._lock.held:
            return
        if kind is None:
            self.commit()
        else:
            self.abandon()

    # -- the protocol --------------------------------------------------------------------------

    def commit(self) -> Path:
        """List every file in the manifest, swap the staged folder in, release the lock.

        Returns
        -------
        pathlib.Path
            :attr:`target`.

        Raises
        ------
        RunFolderError
            If foreign files appeared in the target while the run was written (the complete
            run is then left in :attr:`path`).
        """
        if self.committed:
            return self.target
        try:
            self._check_target()
            _write_manifest(self.path, self.writer, complete=True)
            if self.target.exists():
                _exchange(self.path, self.target)
                shutil.rmtree(self.path, ignore_errors=True)
            else:
                os.rename(self.path, self.target)
            self.committed = True
        finally:
            self._lock.release()
        return self.target

    def abandon(self) -> Path:
        """Release the lock and leave the staged folder (marked incomplete) where it is.

        Returns
        -------
        pathlib.Path
            :attr:`path`, the partial output.
        """
        self._lock.release()
        return self.path

    def _check_target(self) -> None:
        if not self.target.exists() or self.overwrite:
            return
        foreign = foreign_files(self.target)
        if foreign:
            shown = ", ".join(foreign[:5]) + (f" and {len(foreign) - 5} more"
                                              if len(foreign) > 5 else "")
            raise RunFolderError(f"{self.target}: holds files no run wrote ({shown}); choose "
                                 "another folder, or pass --overwrite (overwrite=True) to "
                                 "replace the folder wholesale")

    def _fresh_staging(self) -> None:
        if self.path.exists():
            if not (self.path / MANIFEST).is_file() and not self.overwrite:
                raise RunFolderError(f"{self.path}: exists and is not a staged run folder; "
                                     "move it away or pass --overwrite")
            logger.warning("%s: removing the partial output of an earlier run that did not "
                           "finish", self.path)
            _remove(self.path)
        try:
            self.path.mkdir()
        except OSError as exc:
            raise RunFolderError(f"{self.path}: cannot create the staging folder ({exc})"
                                 ) from exc
        _write_manifest(self.path, self.writer, complete=False)


def open_run_folder(target: str | Path, *, overwrite: bool = False,
                    writer: str = "executor") -> RunFolder:
    """Lock ``target``, check it and stage a fresh sibling to write into (see :class:`RunFolder`).

    Use as ``with open_run_folder(out) as folder: write into folder.path``: the folder is
    committed when the block ends normally and left staged (incomplete) when it raises.
    """
    return RunFolder(target, overwrite=overwrite, writer=writer)


@contextlib.contextmanager
def amend_run_folder(target: str | Path) -> Iterator[Path]:
    """Add files to a committed run folder under its lock; they join its manifest on exit.

    Yields
    ------
    pathlib.Path
        The folder itself (write new files into it).

    Raises
    ------
    RunFolderError
        If ``target`` is not a complete run folder (or holds foreign files).
    RunFolderBusyError
        If it is being written.
    """
    folder = Path(target).absolute()
    manifest = read_manifest(folder)
    if manifest is None or not manifest.get("complete"):
        raise RunFolderError(f"{target}: not a complete run folder")
    lock = _Lock(folder)
    try:
        if foreign_files(folder):
            raise RunFolderError(f"{target}: holds files no run wrote; not amended")
        yield folder
        _write_manifest(folder, manifest.get("writer", "executor"), complete=True)
    finally:
        lock.release()


def staging_path(target: str | Path) -> Path:
    """Where a run on ``target`` is written before it is complete."""
    target = Path(target)
    return target.with_name(target.name + STAGING_SUFFIX)


def read_manifest(folder: str | Path) -> dict | None:
    """The folder's manifest, or None if it has none (or an unreadable one)."""
    try:
        data = json.loads((Path(folder) / MANIFEST).read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def foreign_files(folder: str | Path) -> list[str]:
    """Files in ``folder`` that its manifest does not list with their current size.

    All of them if it has no complete manifest; none for an empty folder.
    """
    folder = Path(folder)
    present = _listing(folder)
    present.pop(MANIFEST, None)
    manifest = read_manifest(folder)
    listed = manifest.get("files", {}) if manifest and manifest.get("complete") else {}
    if not isinstance(listed, dict):
        listed = {}
    return sorted(name for name, size in present.items() if listed.get(name) != size)


# -- internals ------------------------------------------------------------------------------


class _Lock:
    """An exclusive, non-blocking ``flock`` on ``.NAME.lock`` beside the target."""

    def __init__(self, target: Path) -> None:
        self.path = target.with_name(f".{target.name}.lock")
        self.held = False
        for _ in range(3):
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                raise RunFolderBusyError(f"{target}: another process is writing this run "
                                         "folder; wait for it or choose another one") from None
            # The previous holder unlinks the file before unlocking: a lock taken on an
            # unlinked file is no lock, so take it again on the new one.
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                self._fd, self.held = fd, True
                return
            os.close(fd)
        raise RunFolderBusyError(f"{target}: its lock file keeps being replaced")

    def release(self) -> None:
        if not self.held:
            return
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.path)
        os.close(self._fd)
        self.held = False


def _listing(folder: Path) -> dict[str, int]:
    """``relative path -> size`` of every file below ``folder`` (symlinks as files)."""
    out = {}
    for root, _, files in os.walk(folder):
        for name in files:
            path = Path(root, name)
            try:
                out[path.relative_to(folder).as_posix()] = path.lstat().st_size
            except OSError:
                continue
    return out


def _write_manifest(folder: Path, writer: str, complete: bool) -> None:
    files = _listing(folder)
    files.pop(MANIFEST, None)
    data = {"writer": writer, "complete": complete, "pid": os.getpid(),
            "time": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "files": files}
    tmp = folder / f"{MANIFEST}.{os.getpid()}.tmp"
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    os.replace(tmp, folder / MANIFEST)


def _exchange(a: Path, b: Path) -> None:
    """Swap two directories atomically (``renameat2``), or by two renames where unsupported."""
    renameat2 = getattr(_libc(), "renameat2", None)
    if renameat2 is not None:
        if renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b),
                     _RENAME_EXCHANGE) == 0:
            return
        err = ctypes.get_errno()
        if err not in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP):
            raise OSError(err, os.strerror(err), str(a), None, str(b))
    # Two renames: a kill between them leaves b at b.replaced, restored by _recover.
    replaced = b.with_name(b.name + _REPLACED_SUFFIX)
    os.rename(b, replaced)
    os.rename(a, b)
    os.rename(replaced, a)


def _recover(target: Path) -> None:
    """Undo a two-rename exchange that a kill interrupted (the lock is held)."""
    replaced = target.with_name(target.name + _REPLACED_SUFFIX)
    if not replaced.exists() or not (replaced / MANIFEST).exists():
        return
    if target.exists():
        _remove(replaced)
    else:
        os.rename(replaced, target)


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    else:
        path.unlink()


_LIBC: ctypes.CDLL | None = None


def _libc() -> ctypes.CDLL:
    global _LIBC
    if _LIBC is None:
        _LIBC = ctypes.CDLL(None, use_errno=True)
    return _LIBC


__all__ = ["MANIFEST", "STAGING_SUFFIX", "RunFolder", "amend_run_folder", "foreign_files",
           "open_run_folder", "read_manifest", "staging_path"]
