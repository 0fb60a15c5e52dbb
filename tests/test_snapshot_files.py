"""Snapshot files: a versioned .npz that ``Simulation.load`` reads back exactly — and refuses,
with a SnapshotError naming the field and before any simulation is built, when it is not one:
truncated, not a zip, wrong dtypes, NaN, absurd sizes, object arrays (no pickle ever runs),
missing fields, unknown versions, forged classes, out-of-range indices."""
import io
import json
import pathlib
import zipfile

import numpy as np
import pytest

from engine import Simulation, SnapshotError
from engine.snapshot import FORMAT, VERSION


class Counting(Simulation):
    """A Simulation that counts how many were built: a refused file must build none."""
    built = 0

    def __init__(self, *args, **kwargs):
        Counting.built += 1
        super().__init__(*args, **kwargs)


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """A small body of two materials with a polygon obstacle and a stirrer, saved."""
    sim = Simulation(dim=2, domain=(1.0, 0.8), spacing=0.05, preset="fast")
    sim.add_block((0.0, 0.0), (0.4, 0.4))
    sim.add_block((0.6, 0.5), (0.8, 0.7), material="honey")
    sim.add_effect("obstacle", shape="polygon", points=[(0.5, 0.0), (0.7, 0.0), (0.6, 0.2)])
    sim.stir((0.2, 0.2), (1.0, 0.0))
    for _ in range(3):
        sim.step()
    path = tmp_path_factory.mktemp("files") / "level.npz"
    sim.save(path)
    return path, sim


def members(path):
    with zipfile.ZipFile(path) as z:
        return {name: z.read(name) for name in z.namelist()}


def pack(path, files):
    with zipfile.ZipFile(path, "w") as z:
        for name, data in files.items():
            z.writestr(name, data)
    return path


def npy(array):
    out = io.BytesIO()
    np.save(out, array, allow_pickle=True)
    return out.getvalue()


def read_npy(data):
    return np.load(io.BytesIO(data), allow_pickle=False)


def meta_of(files):
    return json.loads(read_npy(files["meta.npy"]).tobytes())


def with_meta(files, meta):
    return dict(files, **{"meta.npy": npy(np.frombuffer(json.dumps(meta).encode(), np.uint8))})


def component(meta, name):
    """The fluid entity's node of class ``name``."""
    world = meta["world"]
    nodes = dict(world["entities"])[world["fluid"]]
    (node,) = [n for _, n in nodes if n.get("$obj", "").endswith(f":{name}")]
    return node


def member(meta, name, field):
    return component(meta, name)["f"][field]["$a"] + ".npy"


# --- what a file is --------------------------------------------------------------------------
def test_a_saved_file_is_a_versioned_npz_of_plain_arrays_that_loads_exactly(saved):
    path, sim = saved
    with np.load(path, allow_pickle=False) as f:
        meta = json.loads(f["meta"].tobytes())
        dtypes = {f[k].dtype.name for k in f.files}
    assert meta["format"] == FORMAT and meta["version"] == VERSION == 1
    assert meta["settings"]["solver"] == sim.solver and meta["settings"]["dim"] == 2
    assert dtypes <= {"bool", "uint8", "int32", "int64", "float32", "float64"}
    loaded = Simulation.load(path)
    for a, b in [(loaded.positions, sim.positions), (loaded.velocities, sim.velocities),
                 (loaded.ids, sim.ids), (loaded.material_ids, sim.material_ids)]:
        assert np.array_equal(a, b)
    assert loaded.time == sim.time and loaded.materials == sim.materials
    assert loaded.effects == sim.effects and loaded.stirrer is not None
    assert loaded.stirrer.velocity.tolist() == [1.0, 0.0]
    loaded.close()


def test_saving_replaces_a_file_whole_and_leaves_no_temporary(saved, tmp_path):
    _, sim = saved
    target = tmp_path / "slot.npz"
    target.write_bytes(b"an older save")
    sim.save(target)
    assert Simulation.load(target).count == sim.count
    assert sorted(p.name for p in tmp_path.iterdir()) == ["slot.npz"]


# --- hostile files ---------------------------------------------------------------------------
def _set(meta, name, field, value):
    component(meta, name)["f"][field] = value
    return meta


def _array(files, meta, name, field, change):
    key = member(meta, name, field)
    array = read_npy(files[key]).copy()
    return dict(files, **{key: npy(change(array))})


def _nan(a):
    a[0, 0] = np.nan
    return a


def _poke(index, value):
    def change(a):
        a[index] = value
        return a
    return change


def _forged_header(files, meta):
    """A member whose header claims 10¹² rows of float64 over a few bytes of data."""
    out = io.BytesIO()
    np.lib.format.write_array_header_1_0(out, {"descr": "<f8", "fortran_order": False,
                                               "shape": (10 ** 12, 2)})
    out.write(b"\0" * 64)
    return dict(files, **{member(meta, "Position", "data"): out.getvalue()})


def _meta_edit(edit):
    def case(files, meta):
        edit(meta)
        return with_meta(files, meta)
    return case


def _drop_component(meta):
    world = meta["world"]
    for entry in world["entities"]:
        if entry[0] == world["fluid"]:
            entry[1] = [c for c in entry[1] if not c[1].get("$obj", "").endswith(":Fluid")]


# name: (files, meta → the hostile members, what the message must name)
HOSTILE = {
    "wrong dtype float16": (lambda f, m: _array(f, m, "Position", "data", lambda a: a.astype(np.float16)),
                            "dtype"),
    "wrong dtype int64 positions": (lambda f, m: _array(f, m, "Position", "data", lambda a: a.astype(np.int64)),
                                    "Position.data: dtype int64"),
    "big-endian floats": (lambda f, m: _array(f, m, "Velocity", "data", lambda a: a.astype(">f8")), "dtype"),
    "NaN position": (lambda f, m: _array(f, m, "Position", "data", _nan), "Position.*NaN"),
    "infinite velocity": (lambda f, m: _array(f, m, "Velocity", "data", _poke((1, 1), np.inf)),
                          "Velocity.*NaN or infinite"),
    "position outside the domain": (lambda f, m: _array(f, m, "Position", "data", _poke((0, 0), 50.0)),
                                    "Position.data.*outside"),
    "negative mass": (lambda f, m: _array(f, m, "Mass", "data", _poke(0, -1.0)), "Mass.data"),
    "rows not the capacity": (lambda f, m: _array(f, m, "Velocity", "data", lambda a: a[:-1]),
                              "Velocity.data.*rows"),
    "neighbour index out of range": (
        lambda f, m: _array(f, m, "FluidNeighbours", "index", _poke((0, 0), 10 ** 6)), "FluidNeighbours.index"),
    "grid start out of range": (lambda f, m: _array(f, m, "CellGrid", "start", _poke(-1, 10 ** 6)),
                                "CellGrid.start"),
    "material index out of range": (lambda f, m: _array(f, m, "Phase", "data", _poke(0, 7)), "Phase.data"),
    "obstacle vertices out of range": (lambda f, m: _array(f, m, "Obstacles", "last", _poke(0, 99)),
                                       "Obstacles.last"),
    "header claims 10^12 rows": (_forged_header, "does not match"),
    "object array": (lambda f, m: dict(f, **{member(m, "Mass", "data"): npy(np.array([1.0, "x"], object))}),
                     "object array"),
    "absurd capacity": (_meta_edit(lambda m: _set(m, "Fluid", "capacity", 10 ** 12)), "Fluid.capacity"),
    "count above capacity": (_meta_edit(lambda m: _set(m, "Fluid", "count", 10 ** 6)), "Fluid.count"),
    "count not a number": (_meta_edit(lambda m: _set(m, "Fluid", "count", "many")), "Fluid.count"),
    "unknown version": (_meta_edit(lambda m: m.update(version=99)), "version: 99"),
    "not a Flot file": (_meta_edit(lambda m: m.update(format="something else")), "format"),
    "missing clock field": (_meta_edit(lambda m: m["clock"].pop("time")), "clock.time: missing"),
    "missing settings": (_meta_edit(lambda m: m.pop("settings")), "settings: missing"),
    "bad dimension": (_meta_edit(lambda m: m["settings"].update(dim=7)), "settings.dim"),
    "huge domain": (_meta_edit(lambda m: m["settings"].update(domain=[1e9, 1e9])), "settings.domain"),
    "NaN gravity setting": (_meta_edit(lambda m: m["settings"].update(gravity=[float("nan"), 0.0])),
                            r"settings.gravity\[0\]"),
    "class off the whitelist": (_meta_edit(lambda m: component(m, "Walls").update({"$obj": "os:system"})),
                                "'os:system' is not a Flot component class"),
    "fluid entity without Fluid": (_meta_edit(_drop_component), "no Fluid"),
    "component not an object": (_meta_edit(lambda m: m["world"]["entities"][0][1].append([None, 5])),
                                r"world.entities\[0\]\[\d+\]: must be \[alias, component object\]"),
    "missing array": (lambda f, m: {k: v for k, v in f.items() if k != member(m, "Mass", "data")},
                      "missing array"),
    "stray member": (lambda f, m: dict(f, **{"e1/evil.npy": npy(np.zeros(3))}), "e1/evil: an array no field"),
    "meta not JSON": (lambda f, m: dict(f, **{"meta.npy": npy(np.frombuffer(b"{not json", np.uint8))}),
                      "meta: not JSON"),
    "meta not text": (lambda f, m: dict(f, **{"meta.npy": npy(np.zeros(4))}), "meta: .*not 1-D uint8"),
    "no meta": (lambda f, m: {k: v for k, v in f.items() if k != "meta.npy"}, "meta: missing"),
}


@pytest.mark.parametrize("name", list(HOSTILE))
def test_a_hostile_file_is_refused_naming_the_field_before_anything_is_built(saved, tmp_path, name):
    path, _ = saved
    files = members(path)
    make, message = HOSTILE[name]
    hostile = pack(tmp_path / "hostile.npz", make(files, meta_of(files)))
    Counting.built = 0
    with pytest.raises(SnapshotError, match=message):
        Counting.load(hostile)
    assert Counting.built == 0


@pytest.mark.parametrize("cut", ["half", "tail", "empty", "text", "single npy"])
def test_a_file_that_is_not_a_whole_npz_is_refused(saved, tmp_path, cut):
    path, _ = saved
    data = path.read_bytes()
    broken = {"half": data[: len(data) // 2], "tail": data[:-40], "empty": b"",
              "text": b"[simulation]\ndim = 2\n", "single npy": npy(np.zeros((3, 2)))}[cut]
    target = tmp_path / "broken.npz"
    target.write_bytes(broken)
    Counting.built = 0
    with pytest.raises(SnapshotError):
        Counting.load(target)
    assert Counting.built == 0


class Evil:
    """Unpickling this touches a marker file: what loading a pickle would run."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (pathlib.Path.touch, (self.marker,))


def test_no_pickle_in_a_file_ever_runs(saved, tmp_path):
    path, _ = saved
    files = members(path)
    marker = tmp_path / "pwned"
    payload = npy(np.array([Evil(marker)], dtype=object))
    np.load(io.BytesIO(payload), allow_pickle=True)      # the control: unpickling does run it
    assert marker.exists()
    marker.unlink()
    for key in ("meta.npy", member(meta_of(files), "Position", "data")):
        hostile = pack(tmp_path / "evil.npz", dict(files, **{key: payload}))
        with pytest.raises(SnapshotError, match="object array"):
            Simulation.load(hostile)
        assert not marker.exists()


def test_extra_texts_ride_along_for_a_replay_and_a_plain_load_ignores_them(saved, tmp_path):
    from engine.snapshot import load_snapshot, save_snapshot
    path, sim = saved
    snap = sim.snapshot()
    target = tmp_path / "log.npz"
    save_snapshot(snap, target, extra={"inputs": '{"calls": []}'})
    again, texts = load_snapshot(target, extra=("inputs",))
    assert texts == {"inputs": '{"calls": []}'} and again.time == snap.time
    assert load_snapshot(target)[1] == {}
    assert Simulation.load(target).count == sim.count
    with pytest.raises(ValueError):
        save_snapshot(snap, target, extra={"../evil": "x"})


def test_a_missing_file_is_a_file_not_found(tmp_path):
    with pytest.raises(FileNotFoundError):
        Simulation.load(tmp_path / "nowhere.npz")
