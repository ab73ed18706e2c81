"""Model files: save -> load -> sample is bit-identical; a damaged, tampered or inconsistent file
is refused at load with an InvalidInputError naming what is wrong, and nothing in it runs."""

import io
import json
import zipfile

import numpy as np
import pytest

from model.errors import InvalidInputError
from model.promp import ProMP
from model.serialization import read_model_file, write_model_file
from model.writhe_promp import MODES, WritheProMP
from scenarios.tasks.two_curl import two_curl_demos


@pytest.fixture(scope="module")
def data():
    return two_curl_demos(30, 200, rng=np.random.default_rng(0))


@pytest.fixture(scope="module")
def models(data):
    demos, contexts = data
    rest = np.concatenate([np.repeat(demos[:, :1], 15, 1), demos, np.repeat(demos[:, -1:], 15, 1)],
                          axis=1)  # the same demos standing still at both ends
    return {
        "context": WritheProMP(random_state=1).fit(demos, contexts),
        "free": WritheProMP(random_state=np.random.default_rng(1)).fit(rest),
    }


@pytest.fixture(scope="module")
def saved(models, tmp_path_factory):
    path = tmp_path_factory.mktemp("model") / "model.npz"
    models["context"].save(path)
    return path


@pytest.mark.parametrize("kind", ["context", "free"])
def test_save_load_sample_bit_identical(models, data, kind, tmp_path):
    model = models[kind]
    path = tmp_path / "model.npz"
    model.save(path)
    loaded = WritheProMP.load(path)
    assert loaded.discovery_ is None and loaded.get_params()["n_basis"] == model.n_basis
    ctx = data[1][1] if kind == "context" else None
    for mode in MODES:
        kw = {"writhe": model.writhe_[2] * 1.01} if mode == "conditioned" else {}
        a = model.sample(7, ctx, mode=mode, beta=0.3, rng=np.random.default_rng(42), **kw)
        b = loaded.sample(7, ctx, mode=mode, beta=0.3, rng=np.random.default_rng(42), **kw)
        for field in ("positions", "velocities", "accelerations", "weights"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    np.testing.assert_array_equal(model.perturb(0, 0.01, ctx).positions,
                                  loaded.perturb(0, 0.01, ctx).positions)
    pos = model.sample(3, ctx, rng=np.random.default_rng(0)).positions
    np.testing.assert_array_equal(model.writhe_vectors(pos, ctx), loaded.writhe_vectors(pos, ctx))
    assert loaded.writhe_explained_ == model.writhe_explained_
    assert loaded.promp_.rest_ends_ == model.promp_.rest_ends_
    if kind == "free":
        assert model.promp_.rest_ends_ == ("start", "end")


def test_a_generator_random_state_is_not_written(models, tmp_path):
    models["free"].save(tmp_path / "m.npz")
    meta, _ = read_model_file(tmp_path / "m.npz")
    assert meta["params"]["random_state"] is None and meta["format"] == "writhe-promp"


def test_promp_state_round_trip(data):
    promp = ProMP(12, rest="none").fit(data[0])
    again = ProMP.from_state(*promp.to_state())
    for attr in ("weights_", "mean_", "cov_", "noise_cov_", "times_"):
        np.testing.assert_array_equal(getattr(again, attr), getattr(promp, attr))
    np.testing.assert_array_equal(again.sample(4, rng=np.random.default_rng(0)),
                                  promp.sample(4, rng=np.random.default_rng(0)))


# ------------------------------------------------------------------ the container
def _zip(members: dict[str, bytes]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for name, raw in members.items():
            zf.writestr(name, raw)
    return buf.getvalue()


def _npy(array, allow_pickle=False) -> bytes:
    buf = io.BytesIO()
    np.save(buf, array, allow_pickle=allow_pickle)
    return buf.getvalue()


class _Bomb:
    """Unpickling it would create a file: proof that nothing in a model file runs."""

    def __init__(self, path):
        self.path = path

    def __reduce__(self):
        return (open, (str(self.path), "w"))


def test_damaged_containers_are_refused(saved, tmp_path):
    raw = saved.read_bytes()
    meta = _npy(np.asarray(json.dumps({"format": "writhe-promp", "version": 2})))
    marker = tmp_path / "executed"
    huge_header = bytearray(_npy(np.zeros(3)))
    huge_header[:] = huge_header.replace(b"(3,)", b"(10000000000,)", 1)
    cases = {
        "empty": (b"", "not a model file"),
        "text": (b"hello, world", "not a model file"),
        "truncated": (raw[: len(raw) // 2], "not a model file|damaged"),
        "no meta": (_zip({"a.npy": _npy(np.zeros(3))}), "no JSON description"),
        "not npy": (_zip({"meta.npy": meta, "notes.txt": b"hi"}), "unexpected member"),
        "pickle": (_zip({"meta.npy": meta,
                         "x.npy": _npy(np.array([_Bomb(marker)], dtype=object), True)}),
                   "dtype object"),
        "absurd": (_zip({"meta.npy": meta, "x.npy": bytes(huge_header)}), "absurd shape"),
        "short data": (_zip({"meta.npy": meta, "x.npy": _npy(np.zeros(30))[:-80]}),
                       "truncated or tampered"),
        "text array": (_zip({"meta.npy": meta, "x.npy": _npy(np.array(["a", "b"]))}),
                       "text where numbers belong"),
        "bad json": (_zip({"meta.npy": _npy(np.asarray("{not json"))}), "not valid JSON"),
        "json list": (_zip({"meta.npy": _npy(np.asarray("[1, 2]"))}), "not a JSON object"),
        "other format": (_zip({"meta.npy": _npy(np.asarray(
            json.dumps({"format": "writhe-promp", "version": 1})))}), "version 1"),
    }
    for name, (content, match) in cases.items():
        path = tmp_path / f"{name.replace(' ', '_')}.npz"
        path.write_bytes(content)
        with pytest.raises(InvalidInputError, match=match):
            WritheProMP.load(path)
    assert not marker.exists()
    with pytest.raises(InvalidInputError, match="no such"):
        WritheProMP.load(tmp_path / "missing.npz")


def test_a_flipped_byte_is_caught(saved, tmp_path):
    raw = bytearray(saved.read_bytes())
    raw[len(raw) // 3] ^= 0xFF  # inside some member's data: the zip CRC catches it
    path = tmp_path / "flipped.npz"
    path.write_bytes(bytes(raw))
    with pytest.raises(InvalidInputError):
        WritheProMP.load(path)


# ------------------------------------------------------------------ the content
def _tampered(saved, tmp_path, edit) -> str:
    meta, arrays = read_model_file(saved)
    edit(meta, arrays)
    path = tmp_path / "tampered.npz"
    fmt = {k: meta.pop(k) for k in ("format", "version")}
    assert fmt == {"format": "writhe-promp", "version": 2}
    write_model_file(path, meta, arrays)
    return path


def _set(name, value):
    def edit(meta, arrays):
        arrays[name] = value(arrays[name]) if callable(value) else value
    return edit


def _meta(*keys, value):
    def edit(meta, arrays):
        d = meta
        for k in keys[:-1]:
            d = d[k]
        if value is KeyError:
            del d[keys[-1]]
        else:
            d[keys[-1]] = value
    return edit


def _non_psd(c):
    v = np.linalg.eigh(c)[1][:, -1]
    return c - 10 * np.abs(c).max() * np.outer(v, v)


def _drop(name):
    def edit(meta, arrays):
        del arrays[name]
    return edit


TAMPERINGS = {
    "wrong shape": (_set("promp.mean", lambda a: np.r_[a, 0.0]), "promp.*'mean'.*shape"),
    "negative duration": (_set("promp.duration", np.asarray(-1.0)), "'duration' must be > 0"),
    "non-SPD cov": (_set("promp.cov", _non_psd), "not positive semi-definite"),
    "asymmetric cov": (_set("joint.cov", lambda c: c + np.triu(np.ones_like(c), 1) * c.max()),
                       "not symmetric"),
    "empty times": (_set("promp.times", np.zeros(0)), "'times' has shape"),
    "times backwards": (_set("promp.times", lambda t: t[::-1].copy()), "must start at 0 s"),
    "times past duration": (_set("promp.times", lambda t: 2 * t), "after the duration"),
    "NaN": (_set("segments", lambda s: s * np.nan), "NaN or inf"),
    "int weights": (_set("promp.weights", lambda w: w.astype(np.int64)), "dtype int64"),
    "missing array": (_drop("joint.w_scale"), "'w_scale' is missing"),
    "zero scale": (_set("joint.w_scale", lambda w: 0 * w), "must be > 0"),
    "joint too small": (_set("joint.mean", lambda m: m[:-1]), "joint.*'mean'.*shape"),
    "chunk writhe": (_set("chunk_writhe", lambda c: c[:, :-1]), "chunk_writhe"),
    "basis not orthonormal": (_set("basis.components", lambda c: 2 * c), "orthonormal"),
    "contexts": (_set("contexts", lambda c: c[:-1]), "'contexts' has shape"),
    "absurd n_basis": (_meta("promp", "params", "n_basis", value=10**9), "outside"),
    "n_basis as text": (_meta("params", "n_basis", value="20"), "'n_basis' must be int"),
    "unknown param": (_meta("params", "evil", value=1), "unknown parameters"),
    "bad rest": (_meta("promp", "params", "rest", value="always"), "'rest'"),
    "rest ends": (_meta("promp", "rest_ends", value=["middle"]), "rest_ends"),
    "missing n_chunks": (_meta("n_chunks", value=KeyError), "'n_chunks' is missing"),
    "n_dofs": (_meta("promp", "n_dofs", value=7), "shape|DoFs"),
    "explained": (_meta("writhe_explained", value=3.0), "writhe_explained"),
}


@pytest.mark.parametrize("name", sorted(TAMPERINGS))
def test_every_tampering_is_refused_and_named(saved, tmp_path, name):
    edit, match = TAMPERINGS[name]
    path = _tampered(saved, tmp_path, edit)
    with pytest.raises(InvalidInputError, match=match):
        WritheProMP.load(path)


def test_an_untampered_rewrite_loads(saved, tmp_path):
    path = _tampered(saved, tmp_path, lambda meta, arrays: None)
    assert WritheProMP.load(path).writhe_dim_ >= 1
