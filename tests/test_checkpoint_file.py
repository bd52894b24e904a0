"""Checkpoints as data (spheropoly/io/checkpoint.py): a round trip keeps every array, flag,
shared object and the random stream; loading runs nothing a file holds; unknown versions,
foreign files and pickles are refused in one line; a pickled checkpoint of the earlier format
is converted by an explicit command and then resumes bitwise."""

import io
import json
import pickle
import zipfile

import numpy as np
import pytest

import spheropoly as sp
from spheropoly import __version__
from spheropoly.cli import main
from spheropoly.io import checkpoint
from spheropoly.io.checkpoint import CheckpointError
from spheropoly.scenes.silo import GrainMix, Silo, SiloGeometry

SCENE = """
silo = { width = 12.0, height = 24.0, outlet = 4.0 }
grains = { count = 60, dispersion = 0.2, shape = [{ name = "disk", fraction = 0.5 },
                                                  { name = "pill", fraction = 0.5 }] }
run = { duration = 1.0, save_every = 300, checkpoint_every = 1000 }
"""


@pytest.fixture(scope="module")
def silo():
    mix = GrainMix(shapes=[(sp.shapes.disk(0.5), 0.5), (sp.shapes.load("cow"), 0.5)], count=40,
                   diameter=1.0, dispersion=0.1)
    s = Silo(SiloGeometry(width=10.0, height=20.0, outlet=4.0), mix,
             sp.ContactModel(tangential="cundall-strack", kn=5e5, restitution=0.5, mu=0.5),
             seed=2)
    s.fill(progress=False)
    s.open()
    s.sim.run(steps=300)
    return s


def _rewrite_header(data, change):
    """The checkpoint bytes with its JSON header changed by ``change(header)``."""
    archive = np.load(io.BytesIO(data), allow_pickle=False)
    members = {k: archive[k] for k in archive.files}
    header = json.loads(str(members.pop("header")[()]))
    change(header)
    out = io.BytesIO()
    np.savez(out, header=np.array(json.dumps(header)), **members)
    return out.getvalue()


def test_round_trip_keeps_arrays_flags_shared_objects_and_the_random_stream(silo):
    back = checkpoint.loads(checkpoint.dumps({"silo": silo}, "test"), "test")["silo"]
    a, b = silo.sim, back.sim
    arrays = [k for k, v in a.__dict__.items() if isinstance(v, np.ndarray)]
    assert len(arrays) > 40
    for k in arrays:
        x, y = getattr(a, k), getattr(b, k)
        assert x.dtype == y.dtype and x.shape == y.shape, k
        assert np.array_equal(x, y, equal_nan=True), k
        assert x.flags.writeable == y.flags.writeable, k
    assert not b.packed.vertices.flags.writeable  # the kernels' read-only type survives
    # one shape object per unique shape, shared by the silo and its simulation as before
    assert [id(s) for s in b.unique_shapes] == [id(s) for s in dict.fromkeys(b.shapes)]
    assert {id(s) for s in back.shapes} <= {id(s) for s in b.unique_shapes}
    assert np.array_equal(silo.rng.random(5), back.rng.random(5))
    # and the two go on identically
    a.run(steps=200)
    b.run(steps=200)
    assert np.array_equal(a.pos, b.pos) and np.array_equal(a.f_spring, b.f_spring)


def test_loading_runs_nothing_a_file_holds(silo, tmp_path):
    """A class outside the list is refused before anything is imported or called, and a
    pickle given as a checkpoint is never unpickled."""
    data = checkpoint.dumps({"silo": silo}, "test")
    marker = tmp_path / "ran"

    def plant(header):
        header["root"] = {"O": "os:system", "id": 0, "s": {"D": [["cmd", f"touch {marker}"]]}}
    with pytest.raises(CheckpointError, match="os:system, which a checkpoint may not hold"):
        checkpoint.loads(_rewrite_header(data, plant), "test", source="planted.npz")

    class Boom:
        def __reduce__(self):
            return (open, (str(marker), "w"))
    with pytest.raises(CheckpointError, match="not a spheropoly checkpoint"):
        checkpoint.loads(pickle.dumps({"silo": Boom()}), "test")
    assert not marker.exists()


@pytest.mark.parametrize("case, message", [
    ("version", "checkpoint format version 99, this spheropoly reads version 1"),
    ("format", "not a spheropoly checkpoint \\(no spheropoly-checkpoint header\\)"),
    ("kind", "a 'test' checkpoint, not a 'campaign' one"),
    ("zip", "not a spheropoly checkpoint"),
    ("text", "not a spheropoly checkpoint"),
    ("truncated", "not a spheropoly checkpoint"),
])
def test_foreign_or_unknown_files_are_refused_in_one_line(silo, case, message):
    data = checkpoint.dumps({"silo": silo}, "test")
    kind = "test"
    if case == "version":
        data = _rewrite_header(data, lambda h: h.update(version=99))
    elif case == "format":
        data = _rewrite_header(data, lambda h: h.update(format="other"))
    elif case == "kind":
        kind = "campaign"
    elif case == "zip":
        out = io.BytesIO()
        with zipfile.ZipFile(out, "w") as z:
            z.writestr("readme.txt", "hello")
        data = out.getvalue()
    elif case == "text":
        data = b"positions: 1 2 3\n"
    else:
        data = data[: len(data) // 3]
    with pytest.raises(CheckpointError, match=message) as err:
        checkpoint.loads(data, kind, source="x.npz")
    assert "\n" not in str(err.value)


def test_writing_an_unknown_object_is_refused():
    with pytest.raises(CheckpointError, match="cannot write an object of type"):
        checkpoint.dumps({"f": lambda x: x}, "test")
    with pytest.raises(CheckpointError, match="array of Python objects"):
        checkpoint.dumps({"a": np.array([object()])}, "test")


def _legacy(folder):
    """Turn a run folder's checkpoint into the pickle an earlier version wrote."""
    blob = checkpoint.load(folder / "checkpoint.npz", "silo run")
    old = {"format": 1, "kind": "silo run", "spheropoly_version": __version__, **blob}
    (folder / "checkpoint.pkl").write_bytes(pickle.dumps(old))
    (folder / "checkpoint.npz").unlink()


def test_a_pickled_checkpoint_is_refused_with_the_command_then_converted_and_resumed(
        tmp_path, capsys):
    scene = tmp_path / "s.toml"
    scene.write_text(SCENE)
    old = tmp_path / "sweep" / "runs" / "old"
    assert main(["run", str(scene), "--out", str(old), "--quiet"]) == 0
    _legacy(old)
    capsys.readouterr()
    assert main(["run", "--resume", str(old), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert f"spheropoly checkpoint convert {old}" in err
    assert main(["checkpoint", "convert", str(tmp_path / "sweep")]) == 0  # found below
    assert f"converted {old / 'checkpoint.npz'}" in capsys.readouterr().out
    assert (old / "checkpoint.pkl.converted").is_file()
    assert main(["checkpoint", "convert", str(old)]) == 2  # nothing left to convert
    a = checkpoint.load(old / "checkpoint.npz", "silo run")["silo"].sim
    blob = pickle.loads((old / "checkpoint.pkl.converted").read_bytes())
    b = blob["silo"].sim
    for k in ("pos", "vel", "omg", "ang", "f_spring", "f_key", "pair_gamma"):
        assert np.array_equal(getattr(a, k), getattr(b, k)), k
    assert a.time == b.time and a.step_count == b.step_count
    capsys.readouterr()  # and the converted run continues
    assert main(["run", "--resume", str(old), "--quiet"]) == 0, capsys.readouterr().err
