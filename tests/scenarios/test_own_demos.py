"""Own demonstrations end to end: ``python -m executor run DIR`` and the folders it refuses.

The demonstrations are written here by hand: a reach-and-curl in front of the Panda (m, base
frame): from rest at (0.35, 0, 0.45) the hand reaches forward and down, curls once in a vertical
plane about a point ~0.5 m ahead and 0.42 m high, and ends beside it. Six people did it about
a different point (the context ``curl_x, curl_y``) and at a different pace.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from executor import cli as executor_cli
from model import WritheProMP
from scenarios.cli.executor_run import add_run_parser
from scenarios.demos.files import load_demos
from scenarios.pipeline.plans import sample_plan
from scenarios.pipeline.run import load_model

#: t (s), x, y, z (m) of the reach-and-curl, 17 samples at 4 Hz.
REACH_AND_CURL = """\
0.00, 0.350, 0.000, 0.450
0.25, 0.362, 0.002, 0.446
0.50, 0.395, 0.006, 0.432
0.75, 0.438, 0.010, 0.410
1.00, 0.478, 0.012, 0.392
1.25, 0.505, 0.012, 0.382
1.50, 0.530, 0.011, 0.392
1.75, 0.542, 0.010, 0.418
2.00, 0.533, 0.010, 0.446
2.25, 0.505, 0.012, 0.458
2.50, 0.478, 0.016, 0.446
2.75, 0.468, 0.020, 0.420
3.00, 0.480, 0.024, 0.398
3.25, 0.505, 0.026, 0.392
3.50, 0.528, 0.028, 0.402
3.75, 0.540, 0.030, 0.412
4.00, 0.543, 0.030, 0.414
"""
#: Per person: where the curl is, relative to the table above (dx, dy, dz in m, reached by the
#: time the curl starts at 1.25 s), and how slowly they moved (time factor).
PEOPLE = [(0.00, 0.00, 0.000, 1.00), (0.03, -0.04, 0.010, 1.10), (-0.02, 0.05, -0.010, 0.95),
          (0.04, 0.03, 0.005, 1.05), (-0.03, -0.03, 0.000, 0.90), (0.01, 0.06, -0.005, 1.15)]
CURL_POINT = (0.505, 0.012)


def write_demos(folder: Path, people=PEOPLE, contexts: bool = True) -> Path:
    """The hand-written set as CSV files (and contexts.csv) in ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    rows = [[float(v) for v in line.split(",")] for line in REACH_AND_CURL.splitlines()]
    lines = ["file,curl_x,curl_y"]
    for k, (dx, dy, dz, slow) in enumerate(people):
        text = ["t,x,y,z"]
        for t, x, y, z in rows:
            reached = min(1.0, t / 1.25)
            text.append(f"{t * slow:.3f},{x + reached * dx:.4f},{y + reached * dy:.4f},"
                        f"{z + reached * dz:.4f}")
        (folder / f"demo_{k}.csv").write_text("\n".join(text) + "\n")
        lines.append(f"demo_{k}.csv,{CURL_POINT[0] + dx:.3f},{CURL_POINT[1] + dy:.3f}")
    if contexts:
        (folder / "contexts.csv").write_text("\n".join(lines) + "\n")
    return folder


def run(*argv: str) -> int:
    return executor_cli.main(["run", *argv], extra_commands=[add_run_parser])


def _error_line(err: str) -> str:
    lines = [line for line in err.splitlines()
             if line.strip() and not line.startswith(("pybullet build time", "WARNING"))]
    assert len(lines) == 1 and lines[0].startswith("error:") and "Traceback" not in err, err
    return lines[0]


@pytest.fixture()
def demos_dir(tmp_path) -> Path:
    return write_demos(tmp_path / "demos")


def test_the_hand_written_set_is_read_as_written(demos_dir):
    demos = load_demos(demos_dir)
    assert demos.n_demos == 6 and demos.context_names == ("curl_x", "curl_y")
    np.testing.assert_allclose(demos.contexts[1], [0.535, -0.028])
    assert demos.durations.tolist() == pytest.approx([4.0, 4.4, 3.8, 4.2, 3.6, 4.6])


@pytest.mark.slow
def test_a_folder_runs_end_to_end_and_a_saved_model_gives_the_same_plan(demos_dir, tmp_path,
                                                                        capsys):
    first, second = tmp_path / "learned", tmp_path / "reused"
    assert run(str(demos_dir), "--n-basis", "8", "--mode", "tempered", "--out", str(first)) == 0
    summary = json.loads((first / "summary.json").read_text())
    assert summary["status"] == "ok", summary.get("message")
    meta = json.loads((first / "scenario.json").read_text())
    assert meta["demos_folder"] == str(demos_dir) and meta["n_demos"] == 6
    assert meta["model"]["n_basis"] == 8 and meta["context_names"] == ["curl_x", "curl_y"]
    low, high = np.min(load_demos(demos_dir).contexts, 0), np.max(load_demos(demos_dir).contexts, 0)
    assert np.all((low <= meta["context"]) & (meta["context"] <= high))
    for name in ("model.npz", "log.parquet", "plan.csv", "path3d.png", "model/samples.png"):
        assert (first / name).is_file(), name
    assert "status ok" in capsys.readouterr().out

    assert run(str(demos_dir), "--model", str(first / "model.npz"), "--mode", "tempered",
               "--out", str(second)) == 0
    assert (first / "plan.csv").read_bytes() == (second / "plan.csv").read_bytes()
    again = json.loads((second / "summary.json").read_text())
    assert again["planned_msa"] == summary["planned_msa"]
    assert again["tracking_rms_mm"] == summary["tracking_rms_mm"]
    assert json.loads((second / "scenario.json").read_text())["model_file"] == str(
        first / "model.npz")
    logs = [pd.read_parquet(d / "log.parquet") for d in (first, second)]
    executed = [c for c in logs[0].columns if c.startswith(("tcp_pos", "q_"))]
    assert executed
    pd.testing.assert_frame_equal(logs[0][executed], logs[1][executed])


def test_a_saved_model_samples_bit_identically(demos_dir, tmp_path):
    demos = load_demos(demos_dir)
    model = WritheProMP(n_basis=8, random_state=0).fit(list(demos.positions), demos.contexts,
                                                       times=list(demos.times))
    model.save(tmp_path / "model.npz")
    loaded = load_model(tmp_path / "model.npz")
    context = demos.contexts.mean(axis=0)
    for mode in ("baseline", "mean", "shrunk", "writhe", "writhe-mean", "tempered"):
        a = sample_plan(model, context, mode, 0.5, np.random.default_rng(7))
        b = sample_plan(loaded, context, mode, 0.5, np.random.default_rng(7))
        np.testing.assert_array_equal(a.position, b.position)
        np.testing.assert_array_equal(a.t, b.t)


def _nan_row(folder):
    path = folder / "demo_3.csv"
    lines = path.read_text().splitlines()
    lines[5] = "1.000,0.47,nan,0.39"
    path.write_text("\n".join(lines) + "\n")


def _ragged_row(folder):
    path = folder / "demo_2.csv"
    lines = path.read_text().splitlines()
    lines[4] = "0.750,0.43,0.01"
    path.write_text("\n".join(lines) + "\n")


def _binary_file(folder):
    (folder / "demo_1.csv").write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe\x00binary")


def _mixed(folder):
    np.savez(folder / "demo_9.npz", t=np.linspace(0, 1, 20), position=np.zeros((20, 3)))


def _missing_context_row(folder):
    path = folder / "contexts.csv"
    path.write_text("\n".join(path.read_text().splitlines()[:-1]) + "\n")


def _text_in_contexts(folder):
    path = folder / "contexts.csv"
    path.write_text(path.read_text().replace("0.535", "near"))


def _constant_context(folder):
    path = folder / "contexts.csv"
    rows = [line.split(",") for line in path.read_text().splitlines()]
    path.write_text("\n".join(",".join(r[:2] + ["0.02" if i else r[2]])
                              for i, r in enumerate(rows)) + "\n")


def _time_backwards(folder):
    path = folder / "demo_0.csv"
    lines = path.read_text().splitlines()
    lines[3], lines[4] = lines[4], lines[3]
    path.write_text("\n".join(lines) + "\n")


def _planar_npz(folder):
    for f in folder.iterdir():
        f.unlink()
    for k in range(4):
        np.savez(folder / f"demo_{k}.npz", t=np.linspace(0, 1, 30),
                 position=np.c_[np.cos(np.linspace(0, 3, 30)), np.sin(np.linspace(0, 3, 30))])


def _ragged_npz(folder):
    _planar_npz(folder)
    np.savez(folder / "demo_3.npz", t=np.linspace(0, 1, 30), position=np.zeros((30, 3)))


def _empty(folder):
    for f in folder.iterdir():
        f.unlink()


def _no_contexts(folder):
    (folder / "contexts.csv").unlink()


@pytest.mark.parametrize(("spoil", "people", "says"), [
    (_empty, PEOPLE, "no demonstration files"),
    (_binary_file, PEOPLE, "demo_1.csv: cannot read the file"),
    (_mixed, PEOPLE, "mixes CSV and NPZ"),
    (_missing_context_row, PEOPLE, "contexts.csv: 5 context rows for 6 demo files"),
    (_text_in_contexts, PEOPLE, "contexts.csv: row 3 is not numeric"),
    (_constant_context, PEOPLE, "context curl_y is the same in every demonstration"),
    (_no_contexts, PEOPLE[:2], "2 demonstration(s); learning a model needs at least 3"),
    (None, PEOPLE[:3], "3 demonstration(s); learning a model needs at least 4 (2 context"),
    (_nan_row, PEOPLE, "demo_3.csv: line 6 holds NaN or inf"),
    (_ragged_row, PEOPLE, "demo_2.csv: line 5 has 3 fields but the header has 4"),
    (_time_backwards, PEOPLE, "demo_0.csv: t is not strictly increasing at line 5 (t = 0.5 s"),
    (_planar_npz, PEOPLE, "the demonstrations are 2-D; executing them needs 3-D"),
    (_ragged_npz, PEOPLE, "demo_3.npz: positions are 3-D but demo_0.npz has 2-D"),
    (None, PEOPLE, "shortest demonstration has 17 samples, fewer than the ProMP's 20 basis"),
])
def test_a_bad_folder_is_refused_in_one_line(tmp_path, capsys, spoil, people, says):
    folder = write_demos(tmp_path / "demos", people)
    if spoil is not None:
        spoil(folder)
    assert run(str(folder), "--no-plots", "--out", str(tmp_path / "out")) == 2
    assert says in _error_line(capsys.readouterr().err)
    assert not (tmp_path / "out").exists()


def test_bad_options_with_a_folder_are_refused_in_one_line(demos_dir, tmp_path, capsys):
    out = ["--no-plots", "--n-basis", "8", "--out", str(tmp_path / "out")]
    assert run(str(demos_dir), "--context", "0.7", "0.2", *out) == 2
    line = _error_line(capsys.readouterr().err)
    assert "2 of 2 context values refused" in line
    assert "curl_x = 0.7 is outside the demonstrated range [0.475, 0.545]" in line
    assert "curl_y = 0.2 is outside the demonstrated range [-0.028, 0.072]" in line
    assert run(str(demos_dir), "--context", "0.5", *out) == 2
    assert "takes 2 context values (curl_x, curl_y), got 1" in _error_line(capsys.readouterr().err)

    context_free = write_demos(tmp_path / "no_context", contexts=False)
    model = WritheProMP(n_basis=8).fit(list(load_demos(context_free).positions),
                                       times=list(load_demos(context_free).times))
    model.save(tmp_path / "free.npz")
    assert run(str(demos_dir), "--model", str(tmp_path / "free.npz"), *out[:1]) == 2
    assert "the model takes 0 context values but the demonstrations in" in _error_line(
        capsys.readouterr().err)
    assert run(str(demos_dir), "--model", str(tmp_path / "free.npz"), *out) == 2
    assert "--n-basis and --n-chunks apply only when learning" in _error_line(
        capsys.readouterr().err)
    (tmp_path / "junk.npz").write_text("not a model")
    assert run(str(demos_dir), "--model", str(tmp_path / "junk.npz"), *out[:1]) == 2
    assert "junk.npz is not a model file" in _error_line(
        capsys.readouterr().err)
    assert run(str(demos_dir / "demo_0.csv"), *out) == 2
    assert "is a file; give the folder" in _error_line(capsys.readouterr().err)
    assert not (tmp_path / "out").exists()


def test_an_unknown_name_is_neither_scenario_nor_folder(tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        run(str(tmp_path / "nowhere"))
    assert stop.value.code == 2
    assert "is neither a scenario (feeding, table-touch" in capsys.readouterr().err
