"""Demonstration sets: the :class:`Demos` container and the own-demo file layout.

A demonstration set is a list of timed Cartesian paths in the robot base frame, of possibly
different lengths and durations, with an optional context vector per demonstration.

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
"""

from __future__ import annotations

import csv
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from scenarios.errors import DemoFileError, ScenarioInputError

CSV_COLUMNS = ("t", "x", "y", "z")
CONTEXTS_FILE = "contexts.csv"
_NPZ_KEYS = frozenset({"t", "position", "context", "context_names", "source"})
_DEFAULT_SEED = 0


@dataclass(frozen=True, eq=False)
class Demos:
    """A set of demonstrations in the robot base frame, validated on construction.

    Parameters
    ----------
    times : list of ndarray
        Per demonstration ``(n_i,)`` s, starting at 0 and strictly increasing.
    positions : list of ndarray
        Per demonstration ``(n_i, d)`` m, the same ``d`` for all demonstrations.
    contexts : ndarray or None
        ``(n_demos, d_s)`` context of each demonstration, or None.
    context_names : tuple of str
        ``(d_s,)`` names of the context variables; empty when ``contexts`` is None.
    source : str
        Where the data come from, e.g. ``"synthetic (seeded)"``.

    The arrays are copied and made read-only, so a set can be shared safely.

    Raises
    ------
    ScenarioInputError
        On inconsistent lengths or dimensions, NaN/inf, or times that do not start at 0 or do
        not increase.
    """

    times: list[np.ndarray]
    positions: list[np.ndarray]
    contexts: np.ndarray | None = None
    context_names: tuple[str, ...] = field(default=())
    source: str = "unknown"

    def __post_init__(self) -> None:
        times = [_frozen(t, f"times[{i}]") for i, t in enumerate(_as_list(self.times, "times"))]
        positions = [
            _frozen(p, f"positions[{i}]")
            for i, p in enumerate(_as_list(self.positions, "positions"))
        ]
        if not times:
            raise ScenarioInputError("a demonstration set needs at least one demonstration")
        if len(times) != len(positions):
            raise ScenarioInputError(
                f"{len(times)} time vectors but {len(positions)} position arrays; "
                "give one of each per demonstration"
            )
        dim = None
        for i, (t, p) in enumerate(zip(times, positions, strict=True)):
            _check_times(t, f"times[{i}]")
            if p.ndim != 2 or p.shape[0] != t.shape[0] or p.shape[1] < 1:
                raise ScenarioInputError(
                    f"positions[{i}] has shape {p.shape}; expected ({t.shape[0]}, d) to match "
                    f"times[{i}]"
                )
            dim = p.shape[1] if dim is None else dim
            if p.shape[1] != dim:
                raise ScenarioInputError(
                    f"positions[{i}] is {p.shape[1]}-D but positions[0] is {dim}-D; "
                    "all demonstrations need the same dimension"
                )
        names = tuple(self.context_names)
        contexts = self.contexts
        if contexts is None:
            if names:
                raise ScenarioInputError("context_names given without contexts")
        else:
            contexts = _frozen(contexts, "contexts")
            if contexts.ndim != 2 or contexts.shape[0] != len(times) or contexts.shape[1] < 1:
                raise ScenarioInputError(
                    f"contexts has shape {contexts.shape}; expected ({len(times)}, d_s), "
                    "one row per demonstration"
                )
            if len(names) != contexts.shape[1]:
                raise ScenarioInputError(
                    f"{len(names)} context_names for {contexts.shape[1]} context columns"
                )
            if any(not isinstance(n, str) or not n for n in names) or len(set(names)) < len(names):
                raise ScenarioInputError(f"context_names must be distinct non-empty str: {names}")
        if not isinstance(self.source, str) or not self.source or "\n" in self.source:
            raise ScenarioInputError("source must be a non-empty single-line str")
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "positions", positions)
        object.__setattr__(self, "contexts", contexts)
        object.__setattr__(self, "context_names", names)

    @property
    def n_demos(self) -> int:
        """Number of demonstrations."""
        return len(self.times)

    @property
    def dim(self) -> int:
        """Dimension ``d`` of the positions."""
        return self.positions[0].shape[1]

    @property
    def n_context(self) -> int:
        """Number ``d_s`` of context variables (0 without context)."""
        return 0 if self.contexts is None else self.contexts.shape[1]

    @property
    def durations(self) -> np.ndarray:
        """``(n_demos,)`` s, the last time stamp of each demonstration."""
        return np.array([t[-1] for t in self.times])


def as_generator(rng: np.random.Generator | int | None) -> np.random.Generator:
    """Return ``rng`` as a Generator; None gives the fixed default seed 0 (reproducible sets)."""
    if rng is None:
        return np.random.default_rng(_DEFAULT_SEED)
    if isinstance(rng, np.random.Generator):
        return rng
    if isinstance(rng, int | np.integer) and not isinstance(rng, bool):
        return np.random.default_rng(int(rng))
    raise ScenarioInputError(
        f"rng must be a numpy.random.Generator, an int seed or None, not {rng!r}"
    )


def check_n_demos(n_demos: int | None, default: int, maximum: int | None = None) -> int:
    """Validate a requested number of demonstrations (None gives ``default``)."""
    if n_demos is None:
        return default
    if isinstance(n_demos, bool) or not isinstance(n_demos, int | np.integer) or n_demos < 1:
        raise ScenarioInputError(f"n_demos must be a positive int, got {n_demos!r}")
    if maximum is not None and n_demos > maximum:
        raise ScenarioInputError(f"n_demos={n_demos} but only {maximum} demonstrations exist")
    return int(n_demos)


def scene_box(
    name: str,
    half_extents: Sequence[float],
    position: Sequence[float],
    rgb: Sequence[float],
) -> dict:
    """A scene object: a box of ``half_extents`` (3,) m centred at ``position`` (3,) m, opaque."""
    return {
        "name": name,
        "shape": "box",
        "half_extents": tuple(float(v) for v in half_extents),
        "position": tuple(float(v) for v in position),
        "rgba": (*(float(v) for v in rgb), 1.0),
    }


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

    records = [_read_csv(f) if f.suffix == ".csv" else _read_npz(f) for f in files]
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
        contexts, names = _npz_contexts(files, records)
    elif path.is_dir() and (path / CONTEXTS_FILE).exists():
        contexts, names = _read_contexts_csv(path / CONTEXTS_FILE, files)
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


def _read_csv(path: Path) -> dict:
    try:
        lines = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise DemoFileError(f"{path}: cannot read the file ({exc})") from exc
    source, header, rows, line_numbers = None, None, [], []
    for number, line in enumerate(lines, start=1):
        text = line.strip()
        if not text:
            continue
        if text.startswith("#"):
            body = text[1:].strip()
            if body.lower().startswith("source:"):
                source = body[len("source:") :].strip() or None
            continue
        if header is None:
            header = [name.strip() for name in text.split(",")]
            _check_header(path, header)
            continue
        fields = text.split(",")
        if len(fields) != len(header):
            raise DemoFileError(
                f"{path}: line {number} has {len(fields)} fields but the header has {len(header)}"
            )
        try:
            rows.append([float(v) for v in fields])
        except ValueError as exc:
            raise DemoFileError(f"{path}: line {number} is not numeric ({exc})") from exc
        line_numbers.append(number)
    if header is None:
        raise DemoFileError(f"{path}: empty file; expected a header t,x,y,z and samples")
    data = np.array(rows, dtype=float).reshape(len(rows), len(header))
    bad = ~np.isfinite(data).all(axis=1)
    if bad.any():
        number = line_numbers[int(np.argmax(bad))]
        raise DemoFileError(f"{path}: line {number} holds NaN or inf; every value must be finite")
    order = [header.index(c) for c in CSV_COLUMNS]
    data = data[:, order]
    t = _file_times(path, data[:, 0], [f"line {n}" for n in line_numbers])
    return {"t": t, "position": data[:, 1:], "source": source}


def _check_header(path: Path, header: list[str]) -> None:
    expected = ",".join(CSV_COLUMNS)
    missing = [c for c in CSV_COLUMNS if c not in header]
    if missing:
        raise DemoFileError(f"{path}: missing column(s) {missing}; the header must be {expected}")
    unexpected = [c for c in header if c not in CSV_COLUMNS]
    if unexpected:
        raise DemoFileError(f"{path}: unexpected column(s) {unexpected}; the header is {expected}")
    if len(set(header)) != len(header):
        raise DemoFileError(f"{path}: repeated column in header {header}")


def _read_npz(path: Path) -> dict:
    try:
        with np.load(path, allow_pickle=False) as npz:
            content = {key: npz[key] for key in npz.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise DemoFileError(f"{path}: not a readable NPZ file ({exc})") from exc
    unexpected = sorted(set(content) - _NPZ_KEYS)
    if unexpected:
        raise DemoFileError(
            f"{path}: unexpected array(s) {unexpected}; allowed are {sorted(_NPZ_KEYS)}"
        )
    for key in ("t", "position"):
        if key not in content:
            raise DemoFileError(
                f"{path}: missing array {key!r}; an NPZ demo needs 't' and 'position'"
            )
    t = _numeric(path, content["t"], "t")
    position = _numeric(path, content["position"], "position")
    if t.ndim != 1:
        raise DemoFileError(f"{path}: 't' has shape {t.shape}; expected (n,)")
    if position.ndim != 2 or position.shape[0] != t.shape[0] or position.shape[1] < 1:
        raise DemoFileError(
            f"{path}: 'position' has shape {position.shape}; "
            f"expected ({t.shape[0]}, d) to match 't'"
        )
    if not np.isfinite(position).all():
        row = int(np.argmax(~np.isfinite(position).all(axis=1)))
        raise DemoFileError(f"{path}: 'position' row {row} holds NaN or inf")
    record = {
        "t": _file_times(path, t, [f"sample {i}" for i in range(t.shape[0])]),
        "position": position,
        "source": None,
    }
    if "context" in content:
        context = _numeric(path, content["context"], "context")
        if context.ndim != 1 or context.shape[0] < 1 or not np.isfinite(context).all():
            raise DemoFileError(f"{path}: 'context' must be a finite (d_s,) vector")
        record["context"] = context
        if "context_names" in content:
            names = content["context_names"]
            if names.dtype.kind != "U" or names.shape != context.shape:
                raise DemoFileError(f"{path}: 'context_names' must be {context.shape[0]} str")
            record["context_names"] = tuple(str(n) for n in names)
    elif "context_names" in content:
        raise DemoFileError(f"{path}: 'context_names' given without 'context'")
    if "source" in content:
        source = content["source"]
        if source.dtype.kind != "U" or source.ndim != 0:
            raise DemoFileError(f"{path}: 'source' must be a single str")
        record["source"] = str(source) or None
    return record


def _numeric(path: Path, array: np.ndarray, key: str) -> np.ndarray:
    if array.dtype.kind not in "biuf":
        raise DemoFileError(f"{path}: {key!r} has dtype {array.dtype}; expected numbers")
    return np.asarray(array, dtype=float)


def _file_times(path: Path, t: np.ndarray, where: Sequence[str]) -> np.ndarray:
    if t.shape[0] < 2:
        raise DemoFileError(f"{path}: {t.shape[0]} sample(s); a demonstration needs at least 2")
    if not np.isfinite(t).all():
        raise DemoFileError(f"{path}: {where[int(np.argmax(~np.isfinite(t)))]}: t is NaN or inf")
    steps = np.diff(t)
    if (steps <= 0).any():
        i = int(np.argmax(steps <= 0)) + 1
        raise DemoFileError(
            f"{path}: t is not strictly increasing at {where[i]} (t={t[i]!r} after {t[i - 1]!r})"
        )
    return t - t[0]


def _npz_contexts(
    files: list[Path], records: list[dict]
) -> tuple[np.ndarray | None, tuple[str, ...]]:
    has = ["context" in r for r in records]
    if not any(has):
        return None, ()
    if not all(has):
        missing = files[has.index(False)]
        raise DemoFileError(
            f"{missing}: no 'context' while {files[has.index(True)].name} has one; "
            "either every demo file has a context or none does"
        )
    width = records[0]["context"].shape[0]
    for f, r in zip(files, records, strict=True):
        if r["context"].shape[0] != width:
            raise DemoFileError(
                f"{f}: context has {r['context'].shape[0]} values but {files[0].name} has {width}"
            )
    names = records[0].get("context_names", tuple(f"s{i}" for i in range(width)))
    for f, r in zip(files, records, strict=True):
        if r.get("context_names", names) != names:
            raise DemoFileError(f"{f}: context_names differ from those of {files[0].name}")
    return np.stack([r["context"] for r in records]), names


def _read_contexts_csv(path: Path, files: list[Path]) -> tuple[np.ndarray, tuple[str, ...]]:
    try:
        with path.open(newline="") as f:
            rows = [row for row in csv.reader(f) if row and not row[0].lstrip().startswith("#")]
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise DemoFileError(f"{path}: cannot read the contexts ({exc})") from exc
    if not rows:
        raise DemoFileError(f"{path}: empty; expected a header file,<context names>")
    header = [h.strip() for h in rows[0]]
    if header[0] != "file" or len(header) < 2:
        raise DemoFileError(
            f"{path}: header {header}; the first column must be 'file' followed by context names"
        )
    names = tuple(header[1:])
    if len(set(names)) != len(names) or not all(names):
        raise DemoFileError(f"{path}: context names {names} must be distinct and non-empty")
    values: dict[str, np.ndarray] = {}
    for number, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise DemoFileError(
                f"{path}: row {number} has {len(row)} fields but the header has {len(header)}"
            )
        name = row[0].strip()
        if name in values:
            raise DemoFileError(f"{path}: {name!r} listed twice")
        try:
            vector = np.array([float(v) for v in row[1:]])
        except ValueError as exc:
            raise DemoFileError(f"{path}: row {number} is not numeric ({exc})") from exc
        if not np.isfinite(vector).all():
            raise DemoFileError(f"{path}: row {number} ({name}) holds NaN or inf")
        values[name] = vector
    demo_names = [f.name for f in files]
    unknown = sorted(set(values) - set(demo_names))
    missing = [n for n in demo_names if n not in values]
    if unknown or missing or len(values) != len(files):
        raise DemoFileError(
            f"{path}: {len(values)} context rows for {len(files)} demo files"
            + (f"; no demo file for {unknown}" if unknown else "")
            + (f"; no context for {missing}" if missing else "")
        )
    return np.stack([values[n] for n in demo_names]), names


def _as_list(value: object, name: str) -> list:
    if isinstance(value, np.ndarray) and value.ndim >= 2:
        return list(value)
    if isinstance(value, str) or not isinstance(value, Sequence):
        raise ScenarioInputError(f"{name} must be a list of arrays, one per demonstration")
    return list(value)


def _frozen(value: object, name: str) -> np.ndarray:
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ScenarioInputError(f"{name} is not a numeric array ({exc})") from exc
    if not np.isfinite(array).all():
        raise ScenarioInputError(f"{name} holds NaN or inf; every value must be finite")
    array.setflags(write=False)
    return array


def _check_times(t: np.ndarray, name: str) -> None:
    if t.ndim != 1 or t.shape[0] < 2:
        raise ScenarioInputError(f"{name} has shape {t.shape}; expected (n_i,) with n_i >= 2")
    if t[0] != 0.0:
        raise ScenarioInputError(f"{name} starts at {t[0]!r} s; demonstrations start at t = 0")
    if (np.diff(t) <= 0).any():
        raise ScenarioInputError(f"{name} is not strictly increasing")
