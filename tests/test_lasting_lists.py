"""Neighbour lists that last (systems/neighbour_grid.py, ``Simulation(list_skin=...)``): the
lists filtered from them hold exactly the pairs within h, they are built again as soon as
some particle has moved half the skin, and a simulation that keeps them is the one that
rebuilds its lists every substep, up to rounding."""
import numpy as np
import pytest

from conftest import brute_force_pairs, listed_pairs
from engine import Simulation, scenes
from systems.core.components import (BoundaryNeighbours, BoundaryParticles, FluidNeighbours,
                                     ListSkin, Position)
from systems.rigid_body import RigidBodies


def scattered(rng, dim, solver="wcsph", n=500, skin=0.2):
    box = np.array([1.0, 0.6, 0.4][:dim])
    sim = Simulation(dim=dim, domain=box, spacing=0.05, solver=solver, list_skin=skin)
    sim.add_particles(rng.uniform(0.05, 0.95, (n, dim)) * box)
    return sim


def check_lists(sim):
    pos = sim.positions
    assert listed_pairs(sim.component(FluidNeighbours), sim.count) == brute_force_pairs(pos, pos, sim.h)
    walls = sim.component(BoundaryParticles).position
    assert (listed_pairs(sim.component(BoundaryNeighbours), sim.count)
            == brute_force_pairs(pos, walls, sim.h))


@pytest.mark.parametrize("dim", [2, 3])
def test_filtered_lists_hold_exactly_the_pairs_within_h_while_the_particles_drift(dim, rng):
    sim = scattered(rng, dim)
    skin = sim.component(ListSkin)
    assert skin.skin == pytest.approx(0.2 * sim.h)
    sim.tick("neighbour_grid")
    check_lists(sim)
    moved = np.zeros(sim.count)
    for _ in range(12):       # each particle drifts a random 0.03 h a tick, 0.3 h in all
        pos = sim.component(Position).data
        ids_before = sim.ids
        step = rng.normal(0.0, 0.03 * sim.h / np.sqrt(dim), (sim.count, dim))
        pos[:sim.count] = np.clip(pos[:sim.count] + step, 0.01, 0.39 if dim == 3 else 0.59)
        builds = skin.builds
        moved[np.argsort(ids_before)] += np.linalg.norm(step, axis=1)
        sim.tick("neighbour_grid")
        check_lists(sim)
        if skin.builds > builds:
            moved[:] = 0.0
    assert skin.builds >= 2 and skin.reuses >= 3


def test_lists_are_built_again_once_a_particle_has_moved_half_the_skin(rng):
    sim = scattered(rng, 2)
    skin = sim.component(ListSkin)
    sim.tick("neighbour_grid")
    pos = sim.component(Position).data
    pos[7, 0] += 0.49 * skin.skin          # under half the skin: the lists last
    sim.tick("neighbour_grid")
    assert (skin.builds, skin.reuses) == (1, 1)
    pos = sim.component(Position).data
    pos[7, 0] += 0.02 * skin.skin          # over it, counted from where the lists were built
    sim.tick("neighbour_grid")
    assert (skin.builds, skin.reuses) == (2, 1)
    check_lists(sim)


def test_added_or_removed_particles_build_the_lists_again(rng):
    sim = scattered(rng, 2)
    skin = sim.component(ListSkin)
    sim.tick("neighbour_grid")
    sim.add_particles([[0.5, 0.3]])
    sim.tick("neighbour_grid")
    assert skin.builds == 2
    check_lists(sim)
    sim.remove_particles(lambda p: p[:, 0] < 0.2)
    sim.add_particles(rng.uniform(0.05, 0.15, (3, 2)))     # the count may come back
    sim.tick("neighbour_grid")
    assert skin.builds == 3
    check_lists(sim)


@pytest.mark.parametrize("solver", ["wcsph", "dfsph", "pbf"])
def test_a_dam_break_with_lasting_lists_is_the_one_with_lists_built_every_substep(solver):
    """Lists in another order sum the same pairs in another order, so the states may differ by
    rounding, amplified as the dam breaks. Measured over these ten frames (800 particles):
    1e-13 m (WCSPH, 21 builds for 723 substeps), 2e-15 m (DFSPH and PBF)."""
    runs = [scenes.dam_break(spacing=0.05, solver=solver, list_skin=skin) for skin in (0.0, 0.3)]
    for _ in range(10):
        for sim in runs:
            sim.step(1 / 60)
    plain, lasting = runs
    assert plain.components_of(ListSkin) is None
    assert lasting.component(ListSkin).reuses > 0
    a, b = (np.argsort(s.ids) for s in runs)
    assert np.abs(plain.positions[a] - lasting.positions[b]).max() < 1e-10
    assert np.abs(plain.velocities[a] - lasting.velocities[b]).max() < 1e-8


def body_reactions(skin, substeps=6, dt=1 / 240):
    """The pressure solver's push on a crate in each of ``substeps`` substeps (one system at a
    time, in the schedule's order) of a PBF pool with two materials (masses that differ)."""
    sim = Simulation(domain=(1.6, 0.8), spacing=0.02, solver="pbf", list_skin=skin)
    sim.add_block((0.0, 0.0), (1.6, 0.2), material="honey", hydrostatic=True)
    sim.add_block((0.0, 0.2), (1.6, 0.5), hydrostatic=True)
    sim.add_body("box", size=(0.3, 0.15), density=500.0, position=(0.8, 0.5))
    bodies = sim.components_of(RigidBodies)
    pushes = []
    for _ in range(substeps):
        for system in sim.processor.systems:
            before = bodies.force.copy()
            sim.tick(system.name, dt)
            if system.name == "body_forces":
                pushes.append(bodies.force - before)
    return np.array(pushes), sim


def test_pbfs_push_on_a_body_is_the_same_with_lasting_lists():
    """While its lasting lists hold, PBF solves in the rows' own order, not its sort's (here in
    the first substep: after it the moving crate's walls need lists built again). The body
    reaction reads the masses in the order PBF solved in; it read those of PBF's last sort,
    zeros before any, so the crate felt no push."""
    plain, _ = body_reactions(0.0)
    lasting, _ = body_reactions(0.3)
    assert plain[0, 0, 1] > 100.0                      # the water holds the crate up
    assert np.allclose(lasting, plain, rtol=1e-6, atol=1e-6 * np.abs(plain).max())


def test_wcsph_keeps_lists_by_default_and_the_others_rebuild_them():
    assert Simulation(solver="wcsph").component(ListSkin).skin == pytest.approx(0.2 * 0.04)
    for solver in ("dfsph", "pbf"):
        assert Simulation(solver=solver).components_of(ListSkin) is None
    assert Simulation(solver="wcsph", list_skin=0).components_of(ListSkin) is None


@pytest.mark.parametrize("bad", [-0.1, 1.5, float("nan"), "wide", True])
def test_a_bad_skin_is_refused_by_name(bad):
    with pytest.raises((TypeError, ValueError), match="list_skin"):
        Simulation(solver="wcsph", list_skin=bad)


def test_a_saved_game_with_lasting_lists_continues_bit_for_bit(tmp_path):
    """The lists, their reference positions and their counters are part of the state: a
    restored simulation reuses the lists the original reuses."""
    sim = scenes.dam_break(spacing=0.1, solver="wcsph")
    sim.step(1 / 60)
    sim.save(tmp_path / "game.npz")
    again = Simulation.load(tmp_path / "game.npz")
    for s in (sim, again):
        s.step(1 / 60)
    assert again.component(ListSkin).skin == sim.component(ListSkin).skin
    assert again.component(ListSkin).builds == sim.component(ListSkin).builds
    assert np.array_equal(again.positions, sim.positions)
    assert np.array_equal(again.velocities, sim.velocities)
