"""The model file format: one ``.npz`` of float arrays plus a JSON description, never pickle.

This module knows the container only; each class turns itself into a state and back
(``to_state`` / ``from_state``, validated by :class:`model.state.StateReader`), so nothing here
imports a model class.

A file is a zip archive as written by ``numpy.savez``: ``meta.npy`` holds a 0-d unicode array
with a JSON object ``{"format": "writhe-promp", "version": 2, ...}``, every other member one
array. Reading checks, before any array is loaded, that the archive is a zip, that every member
is a ``.npy`` whose header declares a plain numeric dtype (no objects: ``allow_pickle=False``)
and a size within limits matching the bytes actually stored, and that the JSON parses. Anything
else (an empty, truncated or tampered file) raises :class:`~model.errors.InvalidInputError`
saying what is wrong; nothing in a file is ever executed.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np

from .errors import InvalidInputError

__all__ = ["FORMAT", "VERSION", "read_model_file", "write_model_file"]

FORMAT, VERSION = "writhe-promp", 2
# Limits of a sane model file: elements per array, JSON characters, members.
_MAX_ELEMENTS = 50_000_000
_MAX_META = 1_000_000
_MAX_MEMBERS = 1_000
_DTYPES = {np.dtype(np.float64), np.dtype(np.int64), np.dtype(np.bool_)}


def write_model_file(path: str | Path, meta: dict, arrays: dict[str, np.ndarray]) -> None:
    """Write ``meta`` (JSON-able) and ``arrays`` (numeric) to ``path``.

    ``format`` and ``version`` are added to ``meta``.
    """
    if "meta" in arrays:
        raise InvalidInputError("'meta' is reserved for the JSON description")
    text = json.dumps({"format": FORMAT, "version": VERSION, **meta})
    with open(Path(path), "wb") as f:
        np.savez(f, meta=np.asarray(text), **{k: np.asarray(v) for k, v in arrays.items()})


def _header(zf: zipfile.ZipFile, info: zipfile.ZipInfo) -> tuple[tuple[int, ...], np.dtype]:
    """Shape and dtype declared by one member, checked against its stored size."""
    with zf.open(info) as f:
        try:
            version = np.lib.format.read_magic(f)
            if version == (1, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_1_0(f)
            elif version == (2, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_2_0(f)
            else:
                raise ValueError(f"unsupported .npy version {version}")
        except ValueError as exc:
            raise InvalidInputError(
                f"member {info.filename!r} is not a valid array: {exc}"
            ) from exc
        offset = f.tell()
    count = int(np.prod(shape, dtype=np.int64)) if shape else 1
    if count > _MAX_ELEMENTS or any(s < 0 for s in shape):
        raise InvalidInputError(f"member {info.filename!r} declares an absurd shape {shape}")
    if dtype.kind == "U":
        if info.filename != "meta.npy" or shape != () or dtype.itemsize > 4 * _MAX_META:
            raise InvalidInputError(f"member {info.filename!r} holds text where numbers belong")
    elif dtype not in _DTYPES:
        raise InvalidInputError(f"member {info.filename!r} has dtype {dtype}, which a model "
                                "file never holds")
    if info.file_size != offset + count * dtype.itemsize:
        raise InvalidInputError(
            f"member {info.filename!r} stores {info.file_size - offset} bytes of data for "
            f"shape {shape} ({count * dtype.itemsize} expected): truncated or tampered"
        )
    return shape, dtype


def read_model_file(path: str | Path) -> tuple[dict, dict[str, np.ndarray]]:
    """Read a file written by :func:`write_model_file`: ``(meta, arrays)``.

    Raises
    ------
    InvalidInputError
        If the file is missing, empty, not a zip of arrays, truncated, holds a non-numeric or
        absurdly large array, has no JSON description, or is of another format or version.
    """
    path = Path(path)
    try:
        zf = zipfile.ZipFile(path)
    except FileNotFoundError as exc:
        raise InvalidInputError(f"{path}: no such model file") from exc
    except (zipfile.BadZipFile, OSError, ValueError) as exc:
        raise InvalidInputError(f"{path} is not a model file (not a zip of arrays: {exc})") from exc
    with zf:
        infos = zf.infolist()
        if len(infos) > _MAX_MEMBERS:
            raise InvalidInputError(f"{path}: {len(infos)} members, not a model file")
        names = [i.filename for i in infos]
        if "meta.npy" not in names:
            raise InvalidInputError(f"{path} is not a model file (no JSON description)")
        arrays = {}
        try:
            for info in infos:
                if not info.filename.endswith(".npy"):
                    raise InvalidInputError(f"{path}: unexpected member {info.filename!r}")
                _header(zf, info)
                with zf.open(info) as f:
                    arrays[info.filename[:-4]] = np.lib.format.read_array(f, allow_pickle=False)
        except InvalidInputError:
            raise
        except (zipfile.BadZipFile, EOFError, OSError, ValueError) as exc:
            raise InvalidInputError(f"{path}: damaged archive ({exc})") from exc
    try:
        meta = json.loads(str(arrays.pop("meta")))
    except ValueError as exc:
        raise InvalidInputError(f"{path}: the description is not valid JSON") from exc
    if not isinstance(meta, dict):
        raise InvalidInputError(f"{path}: the description is not a JSON object")
    if meta.get("format") != FORMAT or meta.get("version") != VERSION:
        raise InvalidInputError(
            f"{path}: format {meta.get('format')!r} version {meta.get('version')!r}, expected "
            f"{FORMAT!r} version {VERSION} (refit and save the model with this version)"
        )
    return meta, arrays
