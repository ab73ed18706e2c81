"""Reading and checking one own-demonstration file: a CSV or NPZ demo, or a contexts CSV.

The layout these files follow is described in :mod:`scenarios.demos.files`. Every problem is a
:class:`~scenarios.errors.DemoFileError` naming the file and, where it can, the line or sample.
"""

from __future__ import annotations

import csv
import zipfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from scenarios.errors import DemoFileError

CSV_COLUMNS = ("t", "x", "y", "z")
_NPZ_KEYS = frozenset({"t", "position", "context", "context_names", "source"})


def read_csv(path: Path) -> dict:
    """One CSV demo as ``{"t": (n,) s from 0, "position": (n, 3) m, "source": str or None}``."""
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


def read_npz(path: Path) -> dict:
    """One NPZ demo as :func:`read_csv` gives it, plus ``context`` (d_s,) and names if stored."""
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
            f"{path}: t is not strictly increasing at {where[i]} (t = {t[i]:g} s after "
            f"{t[i - 1]:g} s)"
        )
    return t - t[0]


def npz_contexts(
    files: list[Path], records: list[dict]
) -> tuple[np.ndarray | None, tuple[str, ...]]:
    """The ``(n_demos, d_s)`` contexts and their names from NPZ records (None without)."""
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


def read_contexts_csv(path: Path, files: list[Path]) -> tuple[np.ndarray, tuple[str, ...]]:
    """The ``(len(files), d_s)`` contexts of ``contexts.csv`` in the order of ``files``."""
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
