"""Checkpoints as data (spheropoly/studies/checkpoint.py): a round trip keeps every array, flag,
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
from spheropoly.studies import checkpoint
from spheropoly.studies.checkpoint import CheckpointError
from spheropoly.scenes.silo import GrainMix, Silo, SiloGeometry
from kernel_state import kernel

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
    assert not kernel(b).packed.vertices.flags.writeable  # the kernels' read-only type survives
    # one shape object per unique shape, shared by the silo and its simulation as before
    assert len(a.unique_shapes) == len(b.unique_shapes) >= 2
    assert all(any(s is u for u in b.unique_shapes) for s in back.shapes)
    assert all(any(s is u for u in back.shapes) for s in b.unique_shapes)
    assert np.array_equal(silo.rng.random(5), back.rng.random(5))
    # and the two go on identically
    a.run(steps=200)
    b.run(steps=200)
    assert np.array_equal(a.positions, b.positions)
    assert np.array_equal(kernel(a).f_spring, kernel(b).f_spring)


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
    """Turn a run folder's checkpoint into the pickle an earlier version wrote: the old
    module names, the kernel arrays under their public names, no per-pair damping (the
    version before had none of these)."""
    from spheropoly.simulation.arrays import PRIVATE

    blob = checkpoint.load(folder / "checkpoint.npz", "silo run")
    state = blob["silo"].sim.__dict__
    gamma = state.pop("_pair_gamma")
    for public, private in PRIVATE.items():
        if private in state:
            state[public] = state.pop(private)
    old = {"format": 1, "kind": "silo run", "spheropoly_version": __version__, **blob}
    # protocol 2 names a class in a line of text: the earlier module name put back in
    data = pickle.dumps(old, protocol=2)
    assert data.count(b"spheropoly.studies.scene_run\n") == 1
    data = data.replace(b"spheropoly.studies.scene_run\n", b"spheropoly.silo_job\n")
    (folder / "checkpoint.pkl").write_bytes(data)
    (folder / "checkpoint.npz").unlink()
    return gamma


def test_a_pickled_checkpoint_is_refused_with_the_command_then_converted_and_resumed(
        tmp_path, capsys):
    scene = tmp_path / "s.toml"
    scene.write_text(SCENE)
    old = tmp_path / "sweep" / "runs" / "old"
    assert main(["run", str(scene), "--out", str(old), "--quiet"]) == 0
    gamma = _legacy(old)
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
    np.testing.assert_array_equal(kernel(a).pair_gamma[:int(kernel(a).counts[0])], gamma[:int(kernel(a).counts[0])])
    assert "spheropoly.silo_job" in (old / "checkpoint.pkl.converted").read_bytes().decode(
        "latin-1")
    capsys.readouterr()  # and the converted run continues
    assert main(["run", "--resume", str(old), "--quiet"]) == 0, capsys.readouterr().err


def test_a_crafted_index_is_refused_before_a_kernel_sees_it(silo):
    """Indices the kernels use without bounds checks, set out of range in a well-formed file:
    refused in one line naming the array."""
    sim = silo.sim
    for name, where, bad in (("pair_i", 0, 10 ** 6), ("shape_of", 0, 99), ("f_start", 0, -5),
                             ("edge grid", (0, 3), 10 ** 4)):
        array = kernel(sim).edge_grid[0] if name == "edge grid" else getattr(kernel(sim), name)
        saved = array.copy()
        try:
            array[where] = bad
            data = checkpoint.dumps({"silo": silo}, "test")
        finally:
            array[:] = saved
        with pytest.raises(CheckpointError, match="simulation state is inconsistent") as err:
            checkpoint.loads(data, "test")
        assert name.split("_")[0] in str(err.value) and "\n" not in str(err.value)
    saved = kernel(sim).pos
    try:  # a row of another width would be read past its end
        kernel(sim).pos = np.zeros((len(saved), 3))
        data = checkpoint.dumps({"silo": silo}, "test")
    finally:
        kernel(sim).pos = saved
    with pytest.raises(CheckpointError, match="pos has rows of shape"):
        checkpoint.loads(data, "test")


def test_a_state_saved_with_fewer_threads_gets_a_work_row_per_thread(silo):
    """The rebuild's per-thread scratch of a state saved where numba had fewer threads is
    regrown to this machine's thread count (else the threads beyond it write past its end);
    saved with no row at all, so that the check bites on any machine."""
    import numba

    sim = silo.sim
    saved = kernel(sim).scratch
    try:
        kernel(sim).scratch = saved[:0].copy()
        data = checkpoint.dumps({"silo": silo}, "test")
    finally:
        kernel(sim).scratch = saved
    back = checkpoint.loads(data, "test")["silo"].sim
    assert kernel(back).scratch.shape == (numba.config.NUMBA_NUM_THREADS, saved.shape[1])


@pytest.mark.parametrize("root", [{"O": ["x"], "id": 0, "s": {}}, {"T": 5}, {"D": [[1]]},
                                  {"O": "spheropoly.model:ContactModel", "s": {}},
                                  {"N": "zz", "v": 1}, {"A": "a0"}])
def test_a_malformed_header_is_refused_in_one_line(silo, root):
    data = _rewrite_header(checkpoint.dumps({"x": 1}, "test"), lambda h: h.update(root=root))
    with pytest.raises(CheckpointError) as err:
        checkpoint.loads(data, "test", source="bad.npz")
    assert str(err.value).startswith("bad.npz: ") and "\n" not in str(err.value)


def test_a_state_saved_with_whole_pair_energies_in_its_rows_loads_with_its_energies(silo):
    """States saved before the pair rows held each grain's share of a pair's energies (half
    of a grain–grain pair's, kernels.contact.pair_forces) held the whole: loaded, a
    grain–grain pair's are halved, so energy() before the next step is the saved one."""
    sim = silo.sim
    saved = sim.energy()
    assert saved["elastic"] > 0.0
    state = dict(sim.__dict__)
    del state["_pair_rows"]
    rows = kernel(sim).pair_out.copy()
    n = int(kernel(sim).counts[0])
    grain = kernel(sim).pair_kind[:n] == 0
    assert grain.sum() > 10 and (~grain).sum() > 0  # grain pairs and wall pairs
    rows[:n, 4:6][grain] *= 2.0  # the earlier layout: the whole pair's energies
    state["_pair_out"] = rows
    state["_g_energy"] = kernel(sim).g_energy.copy()
    old = sp.Simulation.__new__(sp.Simulation)
    old.__setstate__(state)
    assert old.energy()["elastic"] == saved["elastic"]
    assert old.energy()["dissipated"] == saved["dissipated"]
