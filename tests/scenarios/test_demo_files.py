"""Own demonstrations on disk: the CSV/NPZ layout, round trips and every malformed file
(scenarios/demos/files.py and readers.py).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from scenarios.demos.container import Demos
from scenarios.demos.files import load_demos, save_demos
from scenarios.errors import DemoFileError, ScenarioInputError
from tests.scenarios.demo_tools import assert_same_demos, first_demos


@pytest.mark.parametrize("fmt", ["csv", "npz"])
@pytest.mark.parametrize("name", ["feeding", "shaking"])
def test_save_load_round_trip(fmt, name, tmp_path, sets):
    demos = first_demos(sets[name], 4)
    written = save_demos(demos, tmp_path / "set", fmt=fmt)
    assert len(written) == 4 + (fmt == "csv" and demos.contexts is not None)
    assert_same_demos(load_demos(tmp_path / "set"), demos)
    single = load_demos(written[1])
    np.testing.assert_array_equal(single.positions[0], demos.positions[1])
    with pytest.raises(ScenarioInputError, match="already holds"):
        save_demos(demos, tmp_path / "set", fmt=fmt)


def test_npz_round_trip_keeps_other_dimensions(tmp_path, sets):
    demos = sets["handwriting"]
    planar = Demos(demos.times[:2], [y[:, 1:] for y in demos.positions[:2]], source="board yz")
    save_demos(planar, tmp_path, fmt="npz")
    assert_same_demos(load_demos(tmp_path), planar)
    with pytest.raises(ScenarioInputError, match="npz"):
        save_demos(planar, tmp_path / "csv", fmt="csv")
    with pytest.raises(ScenarioInputError):
        save_demos(planar, tmp_path / "x", fmt="json")


def test_csv_reader_accepts_comments_column_order_and_offset_times(tmp_path):
    (tmp_path / "a.csv").write_text(
        "# from my robot\n\nz,t,y,x\n0.3,10.0,0.2,0.1\n0.6,10.5,0.5,0.4\n"
    )
    (tmp_path / "contexts.csv").write_text("file,goal\na.csv,0.25\n")
    demos = load_demos(tmp_path)
    np.testing.assert_allclose(demos.times[0], [0.0, 0.5])
    np.testing.assert_allclose(demos.positions[0], [[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]])
    np.testing.assert_allclose(demos.contexts, [[0.25]])
    assert (
        demos.context_names == ("goal",) and demos.source == f"own demonstrations ({tmp_path.name})"
    )


GOOD = "t,x,y,z\n0,0.4,0,0.3\n0.1,0.41,0,0.3\n0.2,0.42,0,0.3\n"
MALFORMED_CSV = {
    "nan": ("t,x,y,z\n0,0.4,0,0.3\n0.1,nan,0,0.3\n", "NaN"),
    "missing-column": ("t,x,y\n0,0.4,0\n0.1,0.41,0\n", "missing column"),
    "extra-column": ("t,x,y,z,w\n0,0.4,0,0.3,1\n0.1,0.41,0,0.3,1\n", "unexpected column"),
    "non-increasing-t": ("t,x,y,z\n0,0.4,0,0.3\n0.2,0.41,0,0.3\n0.2,0.42,0,0.3\n", "increasing"),
    "short-row": ("t,x,y,z\n0,0.4,0,0.3\n0.1,0.41,0\n", "fields"),
    "text": ("t,x,y,z\n0,0.4,0,0.3\n0.1,abc,0,0.3\n", "not numeric"),
    "one-sample": ("t,x,y,z\n0,0.4,0,0.3\n", "at least 2"),
    "empty": ("# nothing\n", "empty"),
}


@pytest.mark.parametrize("case", list(MALFORMED_CSV))
def test_malformed_csv_raises_demo_file_error_naming_the_file(case, tmp_path):
    text, problem = MALFORMED_CSV[case]
    (tmp_path / "demo_000.csv").write_text(GOOD)
    (tmp_path / "demo_001.csv").write_text(text)
    with pytest.raises(DemoFileError, match=problem) as info:
        load_demos(tmp_path)
    assert "demo_001.csv" in str(info.value)


def _npz(path: Path, **arrays) -> None:
    base = {"t": np.array([0.0, 0.1, 0.2]), "position": np.full((3, 3), 0.4)}
    np.savez(path, **{**base, **arrays})


@pytest.mark.parametrize(
    ("arrays", "problem"),
    [
        ({"position": np.full((3, 2), 0.4)}, "2-D"),
        ({"position": np.array([[0.4, 0, 0.3], [np.inf, 0, 0.3], [0.4, 0, 0.3]])}, "NaN or inf"),
        ({"t": np.array([0.0, 0.2, 0.1])}, "increasing"),
        ({"t": np.array([0.0, 0.1])}, "match 't'"),
        ({"context": np.array([1.0, 2.0])}, "context has 2 values"),
        ({"contxt": np.array([1.0])}, "unexpected array"),
        ({"t": np.array(["a", "b", "c"])}, "dtype"),
    ],
)
def test_malformed_npz_raises_demo_file_error_naming_the_file(arrays, problem, tmp_path):
    _npz(tmp_path / "demo_000.npz", context=np.array([1.0]))
    _npz(tmp_path / "demo_001.npz", **{"context": np.array([1.0]), **arrays})
    with pytest.raises(DemoFileError, match=problem) as info:
        load_demos(tmp_path)
    assert "demo_001.npz" in str(info.value)


def test_folder_level_problems_raise_demo_file_error(tmp_path):
    with pytest.raises(DemoFileError, match="no demonstration files"):
        load_demos(tmp_path)
    with pytest.raises(DemoFileError, match="no such file"):
        load_demos(tmp_path / "missing")
    (tmp_path / "a.npz").write_bytes(b"not a zip")
    with pytest.raises(DemoFileError, match="a.npz"):
        load_demos(tmp_path)
    (tmp_path / "a.npz").unlink()
    _npz(tmp_path / "a.npz", context=np.array([1.0]))
    _npz(tmp_path / "b.npz")
    with pytest.raises(DemoFileError, match="b.npz.*either every"):
        load_demos(tmp_path)
    _npz(tmp_path / "b.npz", context=np.array([2.0]))
    (tmp_path / "contexts.csv").write_text("file,s0\na.npz,1\nb.npz,2\n")
    with pytest.raises(DemoFileError, match="contexts.csv.*NPZ"):
        load_demos(tmp_path)
    (tmp_path / "c.csv").write_text(GOOD)
    with pytest.raises(DemoFileError, match="mixes"):
        load_demos(tmp_path)


@pytest.mark.parametrize(
    ("contexts", "problem"),
    [
        ("file,goal\na.csv,1\n", "1 context rows for 2 demo files.*b.csv"),
        ("file,goal\na.csv,1\nb.csv,2\nc.csv,3\n", "no demo file for.*c.csv"),
        ("file,goal\na.csv,1\na.csv,2\n", "listed twice"),
        ("file,goal\na.csv,1\nb.csv,nan\n", "NaN"),
        ("name,goal\na.csv,1\nb.csv,2\n", "'file'"),
        ("file,goal\na.csv,1\nb.csv\n", "fields"),
    ],
)
def test_context_file_problems_name_the_context_file(contexts, problem, tmp_path):
    (tmp_path / "a.csv").write_text(GOOD)
    (tmp_path / "b.csv").write_text(GOOD)
    (tmp_path / "contexts.csv").write_text(contexts)
    with pytest.raises(DemoFileError, match=problem) as info:
        load_demos(tmp_path)
    assert "contexts.csv" in str(info.value)
