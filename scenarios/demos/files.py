"""Own demonstrations on disk: :func:`load_demos` and :func:`save_demos`.

File layout (one file per demonstration; :func:`save_demos` writes it, :func:`load_demos` reads it)
----------------------------------------------------------------------------------------------------
CSV folder::

    demos/
        demo_000.csv      # "# source: ..." comment (optional), header t,x,y,z, one row per sample
        demo_001.csv
        contexts.csv      # optional: header file,<name_1>,...,<name_ds>; one row per demo file

Each CSV holds the columns ``t`` (s) and ``x, y, z`` (m) in any order and nothing else; lines
starting with ``#`` and blank lines are ignored, a ``# source: <text>`` comment names the origin
of the data. ``contexts.csv`` has a ``file`` column naming each demo file (by file name) exactly
once, and one column per context variable.

NPZ folder: ``demo_000.npz``, ... each holding ``t`` ``(n,)`` s and ``position`` ``(n, d)`` m,
optionally ``context`` ``(d_s,)``, ``context_names`` ``(d_s,)`` str and ``source`` (a 0-d str).
Either every file has a ``context`` or none does.

A single file may be loaded too (it gives a one-demonstration set; a lone CSV carries no context).
Times need not start at 0 in a file: they are shifted so that each demonstration starts at
``t = 0``. A folder may not mix CSV and NPZ demonstrations.

Parsing and checking each file is :mod:`scenarios.demos.readers`; this module finds the files,
assembles the :class:`~scenarios.demos.Demos` and writes the layout.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from scenarios.demos.container import Demos
from scenarios.demos.readers import (
    CSV_COLUMNS,
    npz_contexts,
    read_contexts_csv,
    read_csv,
    read_npz,
)
from scenarios.errors import DemoFileError, ScenarioInputError

CONTEXTS_FILE = "contexts.csv"


def save_demos(demos: Demos, folder: str | Path, *, fmt: str = "csv") -> list[Path]:
    """Write ``demos`` to ``folder`` in the layout of this module's docstring.

    Parameters
    ----------
    demos : Demos
        The set to write; CSV needs 3-D positions (columns ``t,x,y,z``).
    folder : str or Path
        Created if missing; it must not already hold demonstration files (nothing is overwritten).
    fmt : {"csv", "npz"}
        File format.

    Returns
    -------
    list of Path
        The files written, demonstrations first (then ``contexts.csv`` for CSV with context).

    Raises
    ------
    ScenarioInputError
        On an unknown format, CSV with ``d != 3``, context names unusable as CSV headers, or a
        folder that already holds demonstrations.
    """
    if not isinstance(demos, Demos):
        raise ScenarioInputError(f"demos must be a Demos, not {type(demos).__name__}")
    if fmt not in ("csv", "npz"):
        raise ScenarioInputError(f"fmt must be 'csv' or 'npz', got {fmt!r}")
    if fmt == "csv" and demos.dim != len(CSV_COLUMNS) - 1:
        raise ScenarioInputError(
            f"the CSV layout is t,x,y,z but the positions are {demos.dim}-D; use fmt='npz'"
        )
    if fmt == "csv" and any("," in n or '"' in n or n == "file" for n in demos.context_names):
        raise ScenarioInputError(
            f"context names {demos.context_names} cannot be CSV headers (no ',', '\"' or 'file')"
        )
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    existing = _demo_files(folder)
    if existing or (folder / CONTEXTS_FILE).exists():
        raise ScenarioInputError(
            f"{folder} already holds demonstration files ({len(existing)}); use an empty folder"
        )
    width = max(3, len(str(demos.n_demos - 1)))
    paths = [folder / f"demo_{i:0{width}d}.{fmt}" for i in range(demos.n_demos)]
    for i, path in enumerate(paths):
        t, p = demos.times[i], demos.positions[i]
        if fmt == "csv":
            with path.open("w", newline="") as f:
                f.write(f"# source: {demos.source}\n# units: t in s, x y z in m\n")
                f.write(",".join(CSV_COLUMNS) + "\n")
                np.savetxt(f, np.column_stack([t, p]), fmt="%.17g", delimiter=",")
        else:
            extra = {}
            if demos.contexts is not None:
                extra = {
                    "context": demos.contexts[i],
                    "context_names": np.array(demos.context_names),
                }
            np.savez(path, t=t, position=p, source=np.array(demos.source), **extra)
    if fmt == "csv" and demos.contexts is not None:
        ctx_path = folder / CONTEXTS_FILE
        with ctx_path.open("w", newline="") as f:
            writer = csv.writer(f, lineterminator="\n")
            writer.writerow(["file", *demos.context_names])
            for path, row in zip(paths, demos.contexts, strict=True):
                writer.writerow([path.name, *(repr(float(v)) for v in row)])
        paths.append(ctx_path)
    return paths


def load_demos(path: str | Path) -> Demos:
    """Read a demonstration set from a folder, or one demonstration from a file.

    Parameters
    ----------
    path : str or Path
        A folder in the layout of this module's docstring, or one ``.csv``/``.npz`` file.

    Returns
    -------
    Demos
        Demonstrations in file-name order; times shifted to start at 0.

    Raises
    ------
    DemoFileError
        Naming the file and the problem: unreadable file, missing or unexpected column, NaN/inf,
        non-increasing ``t``, mixed dimensions, or contexts that do not match the demo files.
    """
    path = Path(path)
    if path.is_dir():
        files = _demo_files(path)
        if not files:
            raise DemoFileError(f"{path}: no demonstration files (*.csv or *.npz) in this folder")
        suffixes = {f.suffix for f in files}
        if len(suffixes) > 1:
            raise DemoFileError(f"{path}: folder mixes CSV and NPZ demonstrations; use one format")
    elif path.is_file():
        if path.suffix not in (".csv", ".npz"):
            raise DemoFileError(f"{path}: not a .csv or .npz demonstration file")
        files = [path]
    else:
        raise DemoFileError(f"{path}: no such file or folder")

    records = [read_csv(f) if f.suffix == ".csv" else read_npz(f) for f in files]
    dims = [r["position"].shape[1] for r in records]
    for f, d in zip(files, dims, strict=True):
        if d != dims[0]:
            raise DemoFileError(
                f"{f}: positions are {d}-D but {files[0].name} has {dims[0]}-D; "
                "all demonstrations need the same dimension"
            )

    if files[0].suffix == ".npz":
        if path.is_dir() and (path / CONTEXTS_FILE).exists():
            raise DemoFileError(
                f"{path / CONTEXTS_FILE}: a contexts file goes with CSV demos; "
                "NPZ demos carry their own 'context'"
            )
        contexts, names = npz_contexts(files, records)
    elif path.is_dir() and (path / CONTEXTS_FILE).exists():
        contexts, names = read_contexts_csv(path / CONTEXTS_FILE, files)
    else:
        contexts, names = None, ()

    sources = {r["source"] for r in records}
    source = sources.pop() if len(sources) == 1 and None not in sources else None
    return Demos(
        times=[r["t"] for r in records],
        positions=[r["position"] for r in records],
        contexts=contexts,
        context_names=names,
        source=source or f"own demonstrations ({path.name})",
    )


def _demo_files(folder: Path) -> list[Path]:
    return sorted(
        f
        for f in folder.iterdir()
        if f.is_file() and f.suffix in (".csv", ".npz") and f.name != CONTEXTS_FILE
    )
