"""Several materials in one body, the bookkeeping: honey and water sharing a neighbour grid and
a solver, each at its own density, mass and viscosity (systems/core/materials.py, systems/density.py),
refused where they cannot mix, and single-material bodies untouched by it. The physics of
their mixing (momentum, layering, sinking) is tests/test_materials_physics.py, which takes the
helpers below."""
import hashlib
import math

import numpy as np
import pytest

import systems.density
import systems.dfsph_kernels
import systems.dfsph
import systems.pbf
import systems.pbf_kernels
import systems.pressure_force
import systems.viscosity_force
import systems.viscosity_implicit
from engine import Simulation, materials, scenes
from systems.core.components import Phase, StepControl, Viscosity
from systems.core.materials import MATERIALS, FluidMaterial
from engine import measures
from engine.measures import densities_now
from engine.scene_file import SceneError, load
from systems.viscosity_implicit import ImplicitViscosity

HONEY = MATERIALS["honey"]
SYRUP = FluidMaterial("syrup", 1420.0, 5.0)
SOLVERS = ("wcsph", "dfsph", "pbf")
# DFSPH's rest jitter is its density tolerance made visible (tests/test_stability.py): a tank
# meant to lie still uses the tighter setting
STILL = {"dfsph": dict(solver_options=dict(tolerance=0.01))}


def two_layers(solver, lower="honey", spacing=0.04, **options):
    """0.8 m wide: water 0.2 m deep over 0.2 m of ``lower`` (None: water too), both laid
    hydrostatic."""
    sim = Simulation(dim=2, domain=(0.8, 0.6), spacing=spacing, solver=solver,
                     **dict(STILL.get(solver, {}), **options))
    sim.add_block((0.0, 0.2), (0.8, 0.4), hydrostatic=True)
    sim.add_block((0.0, 0.0), (0.8, 0.2), material=lower, hydrostatic=True)
    return sim


def by_id(sim, name):
    return getattr(sim, name)[np.argsort(sim.ids)]


def jittered(rng, dim, spacing, lower=SYRUP, **options):
    """A lattice block, jittered by ±0.2 spacing and compressed to 0.9 spacing, ``lower``
    left of x = 1 m and water right of it, with random velocities, far from every wall, no
    gravity."""
    sim = Simulation(dim=dim, domain=(2.0,) * dim, spacing=spacing, gravity=(0.0,) * dim,
                     **options)
    s = 0.9 * spacing
    axis = 1.0 + (np.arange(-6, 6) + 0.5) * s
    pos = np.stack([g.ravel() for g in np.meshgrid(*[axis] * dim, indexing="ij")], axis=1)
    pos += rng.uniform(-0.2, 0.2, pos.shape) * s
    left = pos[:, 0] < 1.0
    sim.add_particles(pos[~left], rng.normal(0, 1.0, pos[~left].shape))
    sim.add_particles(pos[left], rng.normal(0, 1.0, pos[left].shape), material=lower)
    return sim


# --- the API -------------------------------------------------------------------------------
def test_a_block_of_honey_joins_a_water_body():
    sim = Simulation(domain=(1.0, 1.0), spacing=0.05, solver="dfsph")
    assert sim.add_block((0.0, 0.0), (1.0, 0.2)) == 20 * 4
    assert sim.components_of(Phase) is None                     # one material: no Phase yet
    assert sim.components_of(Viscosity) is not None             # water: explicit viscosity
    assert sim.add_block((0.2, 0.2), (0.4, 0.4), material="honey") == 4 * 4
    assert sim.materials == (MATERIALS["water"], HONEY)
    ids = sim.material_ids
    assert ids.tolist() == [0] * 80 + [1] * 16
    np.testing.assert_allclose(sim.rest_densities, np.where(ids == 1, 1420.0, 1000.0))
    np.testing.assert_allclose(sim.masses[ids == 1] / sim.masses[ids == 0][0], 1.42, rtol=1e-12)
    assert sim.mass_of(1) == pytest.approx(1.42 * sim.particle_mass, rel=1e-12)
    # honey's 1e4 Pa·s would cap explicit steps at ~1e-4 s: "auto" now picks implicit
    assert sim.components_of(Viscosity) is None
    assert sim.components_of(ImplicitViscosity) is not None
    assert sim.component(StepControl).viscous_dt == math.inf
    assert sim.effects == ["viscosity"]
    assert sim.add_material("honey") == 1 and sim.add_material(MATERIALS["water"]) == 0
    n = sim.add_particles([[0.7, 0.5], [0.8, 0.5]], material=SYRUP)
    assert n == 2 and sim.material_ids[-2:].tolist() == [2, 2]
    sim.step(1 / 60)                      # rows are re-sorted by cell: materials travel along
    assert np.bincount(sim.material_ids).tolist() == [80, 16, 2]
    assert np.bincount(sim.material_ids, weights=sim.masses) == pytest.approx(
        [80 * sim.mass_of(0), 16 * sim.mass_of(1), 2 * sim.mass_of(2)], rel=1e-12)


@pytest.mark.parametrize("dim", [2, 3])
def test_a_box_half_honey_half_water_is_at_each_ones_rest_density(dim):
    """Solenthaler & Pajarola's number density: every particle at its own ρ0 up to the walls
    and across the interface (Σ mⱼ W would put the interface rows 10–20 % off)."""
    box = (0.5, 0.4, 0.3)[:dim]
    sim = Simulation(dim=dim, domain=box, spacing=0.05, solver="wcsph")
    sim.add_block((0.0,) * dim, (0.5, 0.2) + box[2:])
    sim.add_block((0.0, 0.2) + (0.0,) * (dim - 2), box, material="honey")
    sim.tick("neighbour_grid")
    sim.tick("density")
    np.testing.assert_allclose(sim.densities, sim.rest_densities, rtol=1e-12)
    assert set(np.unique(sim.rest_densities)) == {1000.0, 1420.0}


def test_densities_now_measures_what_the_density_system_computes(rng):
    """measures.densities_now takes the number density too: right after the Density system has
    run it gives back sim.densities, at the walls and across the interface (Σ mⱼ W, which it
    took before, was up to 6 % off in a third of the rows)."""
    for sim in (two_layers("dfsph"), jittered(rng, 2, 0.05, solver="wcsph")):
        sim.tick("neighbour_grid")
        sim.tick("density")
        assert sim.components_of(Phase) is not None
        np.testing.assert_allclose(densities_now(sim), sim.densities, rtol=1e-12)


def test_volume_change_counts_each_material_at_its_own_rest_density():
    """A tank half honey (ρ0 1420), half water, just laid at rest: its volume reads as laid
    (1.2 %: the free surface's rows lack neighbours, as in a tank of water alone), against the
    rest volume Σ mᵢ/ρ0ᵢ; with the water's ρ0 for every particle it read 16 %."""
    sim = two_layers("dfsph")
    water = two_layers("dfsph", lower=None)
    assert measures.volume_change_pct(sim) == pytest.approx(measures.volume_change_pct(water), abs=0.5)
    mean, _ = measures.compression_pct(densities_now(sim), sim.rest_densities)
    assert mean < 1.0


def test_explicit_viscosity_steps_for_the_most_viscous_pair():
    sim = Simulation(domain=(1.0, 1.0), spacing=0.05, solver="dfsph", viscosity_solver="explicit")
    sim.add_block((0.0, 0.0), (1.0, 0.2))
    assert sim.component(StepControl).viscous_dt == pytest.approx(0.125 * 0.1 ** 2 * 1000.0 / 1e-3)
    sim.add_block((0.2, 0.2), (0.4, 0.4), material=SYRUP)
    worst = max(materials.pair_viscosity(a.viscosity, b.viscosity) / a.rest_density
                for a in sim.materials for b in sim.materials)
    assert worst == pytest.approx(5.0 / 1420.0)
    assert sim.component(StepControl).viscous_dt == pytest.approx(0.125 * 0.1 ** 2 / worst)
    assert sim.components_of(Viscosity) is not None           # still explicit, as asked


def test_pair_viscosity_is_the_harmonic_mean():
    assert materials.pair_viscosity(1e-3, 1e4) == pytest.approx(2e-3, rel=1e-6)
    assert materials.pair_viscosity(5.0, 5.0) == 5.0
    assert materials.pair_viscosity(0.0, 1e4) == 0.0
    _, _, pair = materials.tables([MATERIALS["water"], HONEY])
    assert np.array_equal(pair, pair.T) and pair[1, 1] == 1e4


def test_an_emitter_pours_honey_into_water():
    sim = Simulation(domain=(1.0, 1.0), spacing=0.05, solver="dfsph")
    sim.add_block((0.0, 0.0), (1.0, 0.2), hydrostatic=True)
    sim.add_effect("emitter", position=(0.5, 0.8), direction=(0.0, -1.0), speed=1.0,
                   width=0.1, material="honey")
    for _ in range(10):
        sim.step(1 / 60)
    ids = sim.material_ids
    assert (ids == 1).sum() >= 4
    np.testing.assert_allclose(sim.masses[ids == 1], sim.mass_of(1))
    assert sim.components_of(ImplicitViscosity) is not None


def test_a_scene_file_block_names_its_material(tmp_path):
    path = tmp_path / "layers.toml"
    text = ('[simulation]\ndim = 2\ndomain = [1.0, 1.0]\nspacing = 0.05\nsolver = "dfsph"\n\n'
            '[[block]]\nlo = [0.0, 0.0]\nhi = [1.0, 0.2]\n\n'
            '[[block]]\nlo = [0.3, 0.3]\nhi = [0.5, 0.5]\nmaterial = "{}"\n')
    path.write_text(text.format("honey"))
    sim = load(path)
    assert sim.materials[1] == HONEY and (sim.material_ids == 1).sum() == 16
    path.write_text(text.format("lava"))
    with pytest.raises(SceneError, match=r"\[\[block\]\] #2.*lava"):
        load(path)


def snapshot(sim):
    return (sim.count, sim.materials, sim.positions.tobytes(), sim.material_ids.tobytes(),
            sim.effects)


def test_bad_materials_are_refused_naming_the_problem_and_change_nothing():
    sim = Simulation(domain=(1.0, 1.0), spacing=0.05, solver="wcsph")
    sim.add_block((0.0, 0.0), (1.0, 0.3))
    before = snapshot(sim)
    for call, message in [
        (lambda: sim.add_block((0.0, 0.2), (0.5, 0.5), material="honey"),
         r"'honey' overlaps 20 particle\(s\) of 'water'"),
        (lambda: sim.add_block((0.0, 0.0), (0.5, 0.5), material="lava"), "unknown material 'lava'"),
        (lambda: sim.add_particles([[0.525, 0.26]], material="honey"),
         "half a spacing of particles of another material"),
        (lambda: sim.add_block((0.0, 0.5), (0.5, 0.7), material=FluidMaterial("water", 900.0)),
         "same name"),
        (lambda: sim.add_block((0.0, 0.5), (0.5, 0.7),
                               material=FluidMaterial("stiff", 1200.0, stiffness=400.0)),
         "one sound speed"),
        (lambda: sim.add_effect("emitter", position=(0.5, 0.8), material="lava"), "lava"),
    ]:
        with pytest.raises(ValueError, match=message):
            call()
        assert snapshot(sim) == before, message
    assert sim.components_of(Phase) is None
    sim.add_block((0.0, 0.3), (0.5, 0.5), material="honey")     # laid on top: fine
    with pytest.raises(ValueError, match="'water' overlaps .* of 'honey'"):
        sim.add_block((0.2, 0.4), (0.8, 0.8))


# --- single-material bodies are untouched ---------------------------------------------------
PHASE_KERNELS = [(systems.density, "compute_density_phases"),
                 (systems.pressure_force, "wcsph_pressure_force_phases"),
                 (systems.viscosity_force, "explicit_viscosity_phases"),
                 (systems.pbf, "_finish_phases")]
# the solvers' pair passes, one set per dimension: (module, its PAIR_PASSES' several-material fields)
PHASE_PASSES = [(systems.dfsph_kernels, ("factors_phases", "source_phases", "correct_phases")),
                (systems.pbf_kernels, ("lambdas_phases", "corrections_phases"))]


@pytest.mark.parametrize("solver", SOLVERS)
def test_single_material_bodies_never_run_the_several_materials_kernels(solver, monkeypatch):
    calls = []
    for module, name in PHASE_KERNELS:
        original = getattr(module, name)
        monkeypatch.setattr(module, name,
                            lambda *a, _f=original, _n=name: calls.append(_n) or _f(*a))
    def spy(name, kernel):
        return lambda *a: calls.append(name) or kernel(*a)

    for module, names in PHASE_PASSES:
        for dim, passes in module.PAIR_PASSES.items():
            spied = {name: spy(name, getattr(passes, name)) for name in names}
            monkeypatch.setitem(module.PAIR_PASSES, dim, passes._replace(**spied))
    sim = scenes.dam_break(spacing=0.1, solver=solver)
    honey = scenes.build("honey", spacing=0.1, solver=solver, max_substeps=4)
    for _ in range(2):
        sim.step(1 / 60)
        honey.step(1 / 60)
    assert calls == [] and sim.components_of(Phase) is None
    assert np.all(sim.material_ids == 0)
    mixed = two_layers(solver, spacing=0.1)
    mixed.step(1 / 60)
    assert {"compute_density_phases"} <= set(calls)
    # the spies on the solvers' per-dimension passes see their calls
    if solver == "pbf":
        assert {"lambdas_phases", "corrections_phases"} <= set(calls)
    if solver == "dfsph":
        assert {"factors_phases", "source_phases", "correct_phases"} <= set(calls)


def digest(sim):
    h = hashlib.sha256()
    for a in (sim.positions, sim.velocities, sim.densities, sim.pressures, sim.ids):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:16]


# sha256 prefixes of the state after three 1/60 s frames, computed with the code before
# materials (commit f6bce98, with the FASTMATH of systems/core/kernels.py of then less
# "contract" and "reassoc") on the machines named below. WCSPH's dam break keeps that state.
# The others it held (DFSPH's and PBF's dam breaks, honey, float32 DFSPH and the fountain
# without pair data) changed when FASTMATH dropped "arcp" too and float32 DFSPH came to
# compute in float32: by rounding (float64 positions and velocities within a relative 5e-14
# after three frames, python tests/state_digests.py against the commit before), not by
# materials, and their new digests were not recorded on these machines.
RECORDED_ON = {("znver4", "0.68.1", "2.4.6"),      # llvm host CPU, numba, numpy
               ("znver3", "0.68.1", "2.4.6")}
BEFORE = {
    # lists rebuilt every substep, as then (lasting lists keep rows in another order)
    "wcsph": (lambda: scenes.dam_break(spacing=0.1, solver="wcsph", list_skin=0.0),
              {"c1be14a2f385135e"}),
}


@pytest.mark.parametrize("case", sorted(BEFORE))
def test_single_material_state_is_bit_identical_to_before_materials(case):
    import llvmlite.binding
    import numba
    host = (llvmlite.binding.get_host_cpu_name(), numba.__version__, np.__version__)
    if host not in RECORDED_ON:
        pytest.skip(f"digests were recorded on {RECORDED_ON}, this is {host}")
    make, expected = BEFORE[case]
    sim = make()
    for _ in range(3):
        sim.step(1 / 60)
    assert digest(sim) in expected


@pytest.mark.parametrize("solver", SOLVERS)
def test_two_materials_alike_give_the_single_material_state(solver):
    """The several-materials formulas (number density, volume-weighted pressure force,
    per-pair viscosity, inverse-mass PBF weights) reduce to the single-material ones: a dam
    break whose every other particle is an identical "water too" follows the plain one."""
    plain, mixed = (scenes.dam_break(spacing=0.05, solver=solver, column_width=0.5,
                                     column_height=1.0, tank_width=2.0, tank_height=1.5)
                    for _ in range(2))
    mixed.add_material(FluidMaterial("water too", 1000.0, 1e-3))
    mixed.component(Phase).data[:mixed.count:2] = 1
    for _ in range(3):
        plain.step(1 / 60)
        mixed.step(1 / 60)
    for name in ("positions", "velocities", "densities", "pressures"):
        a, b = by_id(plain, name), by_id(mixed, name)
        assert np.abs(a - b).max() <= 1e-10 * np.abs(a).max(), name
