"""The close-packed rest lattices (``Simulation(lattice="hex")`` in 2D, ``"fcc"`` in 3D,
systems/core/lattice.py) and the walls' extrapolated pressure (DFSPH's ``wall_pressure``,
systems/core/wall_pressure.py)."""
import numpy as np
import pytest

from demo.still_water import measure, pool, surface
from engine import Simulation, measures
from engine.snapshot import build
from systems.core.components import BoundaryParticles
from systems.core.kernels import constants
from systems.core.lattice import (KERNEL_RADIUS, fcc_half, hex_spacing, lattice_kernel_sum,
                                  lattice_sites, shear_stiffness, spiky_gradient_normalisation)

SPACING, H = 0.02, 0.04


@pytest.mark.parametrize("code", [0, 1])
def test_the_hex_lattice_has_the_square_lattices_kernel_sum(code):
    """So a particle weighs the same and a boundary particle has the same volume on either."""
    assert lattice_kernel_sum(SPACING, H, 2, code, "hex") == pytest.approx(
        lattice_kernel_sum(SPACING, H, 2, code), rel=1e-12)
    assert 1.05 < hex_spacing(SPACING, H, code) / SPACING < 1.1
    kernel = "spiky" if code == 0 else "poly6"
    sims = [Simulation(domain=(1.0, 0.8), spacing=SPACING, solver="dfsph", lattice=kind,
                       density_kernel=kernel) for kind in ("cubic", "hex")]
    assert sims[0].particle_mass == pytest.approx(sims[1].particle_mass, rel=1e-12)
    volumes = [sim.component(BoundaryParticles).volume for sim in sims]
    assert volumes[0][0] == pytest.approx(volumes[1][0], rel=1e-12)


@pytest.mark.parametrize("code", [0, 1])
def test_the_fcc_lattice_has_the_cubic_lattices_kernel_sum(code):
    assert lattice_kernel_sum(0.05, 0.1, 3, code, "fcc") == pytest.approx(
        lattice_kernel_sum(0.05, 0.1, 3, code), rel=1e-12)
    assert 1.1 < np.sqrt(2.0) * fcc_half(0.05, 0.1, code) / 0.05 < 1.15    # nearest distance


@pytest.mark.parametrize("dim, kind", [(2, "hex"), (3, "fcc")])
def test_a_packed_lattices_gradient_normalisation_makes_its_gradient_exact(dim, kind):
    """Σⱼ Vⱼ (xⱼ − xᵢ) ⊗ ∇Wᵢⱼ = I on the lattice with its own γ (not the cubic one's)."""
    spacing, h = SPACING * (dim - 1), H * (dim - 1)
    offsets, r = lattice_sites(spacing, h, dim, kind)
    inside = (r > 0) & (r < h)
    x, r = offsets[inside], r[inside]
    gamma = spiky_gradient_normalisation(spacing, h, dim, 0, kind)
    assert gamma != pytest.approx(spiky_gradient_normalisation(spacing, h, dim), rel=1e-3)
    c = constants(h, dim).spiky_grad / gamma
    grad = (c * (h - r) ** 2 / r)[:, None] * x          # ∇W at xᵢ − xⱼ = −x
    tensor = (x[:, :, None] * grad[:, None, :]).sum(axis=0) / lattice_kernel_sum(spacing, h, dim, 0, kind)
    assert tensor == pytest.approx(np.eye(dim), abs=1e-12)


def test_a_hex_pool_is_at_rest_density_everywhere_below_its_top_rows():
    """The walls continue the fluid's lattice: along the floor and both side walls (the rows
    end a quarter and three quarters of a site from the left wall, anywhere at the right)
    every particle reads ρ0, as deep inside."""
    sim = Simulation(domain=(1.0, 0.8), spacing=SPACING, solver="dfsph", lattice="hex")
    sim.add_block((0.0, 0.0), (1.0, 0.5))
    pos = sim.positions
    rho = measures.densities_now(sim)
    below = pos[:, 1] < pos[:, 1].max() - 2.5 * H
    near_walls = below & ((pos[:, 0] < H) | (pos[:, 0] > 1.0 - H) | (pos[:, 1] < H))
    assert near_walls.sum() > 100
    assert rho[below] == pytest.approx(1000.0, rel=1e-12)
    rows = np.unique(np.round(pos[:, 1], 9))
    assert np.diff(rows) == pytest.approx(hex_spacing(SPACING, H) * np.sqrt(3) / 2)


def test_an_fcc_pool_is_at_rest_density_everywhere_below_its_top_layers():
    sim = Simulation(dim=3, domain=(1.0, 0.8, 0.5), spacing=0.05, solver="dfsph", lattice="fcc")
    sim.add_block((0.0, 0.0, 0.0), (1.0, 0.5, 0.5))
    pos = sim.positions
    rho = measures.densities_now(sim)
    below = pos[:, 1] < pos[:, 1].max() - 0.25
    assert (below & (pos[:, 2] < 0.1)).sum() > 100 and (below & (pos[:, 1] < 0.1)).sum() > 100
    assert rho[below] == pytest.approx(1000.0, rel=1e-12)


def test_a_hex_block_lies_on_the_domains_lattice_wherever_it_starts():
    sim = Simulation(domain=(1.0, 0.8), spacing=SPACING, solver="wcsph", lattice="hex")
    sim.add_block((0.0, 0.0), (0.4, 0.3))
    sim.add_block((0.613, 0.0), (1.0, 0.3))         # a second block, not aligned with the first
    whole = Simulation(domain=(1.0, 0.8), spacing=SPACING, solver="wcsph", lattice="hex")
    whole.add_block((0.0, 0.0), (1.0, 0.3))
    sites = {tuple(np.round(p, 9)) for p in whole.positions}
    assert all(tuple(np.round(p, 9)) in sites for p in sim.positions)


def test_hex_is_2d_fcc_is_3d_and_a_lattice_is_one_of_the_three():
    with pytest.raises(ValueError, match="lattice"):
        Simulation(lattice="hexagonal")
    with pytest.raises(ValueError, match="'hex' is a 2D lattice"):
        Simulation(dim=3, domain=(1.0, 1.0, 1.0), spacing=0.1, lattice="hex")
    with pytest.raises(ValueError, match="'fcc' is a 3D lattice"):
        Simulation(lattice="fcc")
    with pytest.raises(TypeError, match="wall_pressure"):
        Simulation(solver="dfsph", solver_options={"wall_pressure": 1})


def test_a_hex_snapshot_builds_a_hex_simulation():
    """…with the still-water options, and it goes on as the original (the walls' pressure is
    worked out afresh each solve)."""
    sim = Simulation(domain=(1.0, 0.8), spacing=0.05, solver="dfsph", lattice="hex",
                     solver_options={"wall_pressure": True, "hold_surface": True, "dry_walls": True})
    sim.add_block((0.0, 0.0), (1.0, 0.4))
    sim.step(1 / 60)
    again = build(Simulation, sim.snapshot())
    assert again.lattice == "hex"
    assert np.array_equal(again.component(BoundaryParticles).position,
                          sim.component(BoundaryParticles).position)
    sim.step(1 / 60)
    again.step(1 / 60)
    assert np.array_equal(again.positions, sim.positions)


def _still(lattice, frames, **options):
    sim = pool("dfsph", lattice=lattice, solver_options=options)
    laid = surface(sim)
    for _ in range(frames):
        sim.step(1 / 60)
    return sim, measure(sim, laid)


def test_wall_pressure_holds_a_hex_pool_still_where_a_square_pool_slides():
    """With the walls' extrapolated pressure the column against a side wall is held as the
    others (Akinci's term gives it 84 % of their support). On the square lattice that column
    then slides down along the wall, faster and faster (a square lattice under pressure is
    unstable to shear); on the hexagonal one the pool stays still."""
    square, m_square = _still("cubic", 12, wall_pressure=True)
    hexagonal, m_hex = _still("hex", 12, wall_pressure=True)
    against_wall = square.positions[:, 0] < square.spacing
    assert square.velocities[against_wall, 1].mean() < -0.05           # sliding down, m/s
    assert m_square["speed_p99"] > 0.1
    assert m_hex["speed_p99"] < 0.3 * m_square["speed_p99"]
    assert m_hex["speed_max"] < 0.05


def test_wall_pressure_carries_the_floor_layer():
    """Akinci's walls leave the layer on the floor at about 1.7 × ρ0 g d; the extrapolated
    wall pressure brings it to the bulk's, and the first frame's fastest particle from 0.67
    m/s (the hex pool without it) to below 0.1."""
    _, plain = _still("hex", 1)
    held, first = _still("hex", 1, wall_pressure=True)
    assert plain["speed_max"] > 0.4 and first["speed_max"] < 0.1
    _, later = _still("hex", 60, wall_pressure=True)
    floor_band = later["bands"][-1][2]
    assert floor_band == pytest.approx(1.0, abs=0.1)
    bulk = [ratio for _, _, ratio in later["bands"][2:-1]]
    assert np.mean(bulk) == pytest.approx(1.0, abs=0.08)


def test_wall_pressure_refuses_a_body_of_several_materials():
    sim = Simulation(domain=(1.0, 0.8), spacing=0.05, solver="dfsph",
                     solver_options={"wall_pressure": True})
    sim.add_block((0.0, 0.0), (1.0, 0.2))
    sim.add_block((0.0, 0.25), (1.0, 0.4), material="honey")
    with pytest.raises(ValueError, match="one material"):
        sim.step(1 / 60)


def test_a_hex_pool_with_wall_pressure_meets_the_hydrostatic_targets():
    """Issue 15's pressure targets, 2D DFSPH: the pool hydrostatic error within 1 % without and
    with the floor layer, and every band below the top two, the floor band too, within 3 % of
    ρ0 g d (averaged over the last 0.5 s of 3, as ``python -m demo.still_water --average``)."""
    from demo.still_water import run
    *_, mean = run("dfsph", 2, 3.0, False, 0.5, lattice="hex",
                   solver_options={"wall_pressure": True, "tolerance": 0.01})
    assert mean["error_pct"] < 1.0 and mean["error_with_floor_pct"] < 1.0
    below_top_two = [ratio for k, _, ratio in mean["bands"] if k >= 2]
    assert below_top_two == pytest.approx([1.0] * len(below_top_two), abs=0.03)


def test_a_hex_pool_that_holds_its_surface_comes_to_rest():
    """Issue 15's 2D targets all at once, with the surface held (DFSPH's ``hold_surface``: the
    top rows, below ρ0 where the kernel reaches past the water, no longer sink into the rows
    below), the walls' pressure and both solves converged: after 3 s the 99th percentile of
    speed under 1 mm/s and the fastest under 5 mm/s, the surface within a tenth of a spacing
    of where it was laid, the pool hydrostatic error under 1 % without and with the floor
    layer, every band below the top two within 3 % (the divergence solve at its default)."""
    exact = {"tolerance": 0.001, "max_iterations": 1000}
    sim, held = _still("hex", 180, wall_pressure=True, hold_surface=True, **exact)
    assert held["speed_p99"] < 1e-3 and held["speed_max"] < 5e-3
    assert abs(held["sunk"]) < 0.1 * sim.spacing
    assert held["error_pct"] < 1.0 and held["error_with_floor_pct"] < 1.0
    below_top_two = [ratio for k, _, ratio in held["bands"] if k >= 2]
    assert below_top_two == pytest.approx([1.0] * len(below_top_two), abs=0.03)
    # without the hold the top rows settle: after 1 s the pool moves thirty times faster
    _, settling = _still("hex", 60, wall_pressure=True, **exact)
    assert settling["speed_p99"] > 10 * held["speed_p99"]


def test_shear_waves_grow_on_the_cubic_lattices_and_on_fcc_at_two_spacings_only():
    """Under a uniform pressure the spiky gradient's pair forces push a shear wave on the
    square and the simple cubic lattice further (the column that slides, above), pull every
    one back on the hexagonal lattice at h = 2 spacings, and on FCC only from about 2.05
    spacings: at 2 a wave about 4.8 spacings long along a cube axis grows, the mode the 3D
    pool showed. So FCC takes h = 2.15 spacings where h is not given."""
    for dim in (2, 3):
        assert shear_stiffness(1.0, 2.0, dim, "cubic") < -0.04
    assert shear_stiffness(1.0, 2.0, 2, "hex") > 0.01
    assert shear_stiffness(1.0, 2.0, 3, "fcc") < -0.003
    assert KERNEL_RADIUS["fcc"] == 2.15 and shear_stiffness(1.0, 2.15, 3, "fcc") > 0.0
    assert Simulation(dim=3, domain=(1, 1, 1), spacing=0.05, lattice="fcc").h == 0.05 * 2.15
    assert Simulation(dim=3, domain=(1, 1, 1), spacing=0.05, lattice="fcc", h=0.1).h == 0.1
    assert Simulation(dim=3, domain=(1, 1, 1), spacing=0.05).h == 0.1


def test_dry_walls_leave_a_converged_pool_still_from_its_first_frame():
    """With DFSPH's ``dry_walls``, wall particles above the water (their extrapolated pressure
    not positive) do not push with the fluid particle's own pressure (Akinci's term) either. With that push
    the walls above the 2D pool pushed the surface particles next to them down and away, up to
    21 mm/s in its first 30 frames (99th percentile up to 6.5 mm/s); without it the fastest
    particle stays under 3.3 mm/s and the 99th percentile under 1.1 mm/s."""
    sim = pool("dfsph", lattice="hex", xsph=0.06, solver_options={
        "wall_pressure": True, "dry_walls": True, "hold_surface": True, "tolerance": 0.001,
        "max_iterations": 1000})
    for _ in range(30):
        sim.step(1 / 60)
        speed = np.linalg.norm(sim.velocities, axis=1)
        assert speed.max() < 5e-3 and np.percentile(speed, 99) < 1.5e-3


def test_a_3d_fcc_pool_converged_meets_the_3d_targets():
    """Issue 15's 3D targets: the 3D pool (5 cm) on FCC at its h, with the walls' pressure,
    the surface held, the density solve converged and XSPH at 0.06: after 3 s it moves at
    4.0 mm/s at the 99th percentile, reads 0.83 % without and with the floor layer, every
    band below the top two within 0.973-1.013, its surface 0.07 mm from where it was laid. At
    XSPH's default (0.02) it moves at 7.4 mm/s; at h = 2 spacings, with XSPH at 0.06, a shear
    wave grows out of the calm after 1.5 s (28 mm/s and 1.44 % at 3 s)."""
    sim = pool("dfsph", 3, lattice="fcc", xsph=0.06, solver_options={
        "wall_pressure": True, "hold_surface": True, "tolerance": 0.001, "max_iterations": 1000})
    laid = surface(sim)
    for _ in range(180):
        sim.step(1 / 60)
    m = measure(sim, laid)
    assert m["speed_p99"] < 5e-3
    assert m["error_pct"] < 1.0 and m["error_with_floor_pct"] < 1.0
    assert abs(m["sunk"]) < 0.1 * sim.spacing
    below_top_two = [ratio for k, _, ratio in m["bands"] if k >= 2]
    assert below_top_two == pytest.approx([1.0] * len(below_top_two), abs=0.03)


def test_a_dam_break_that_holds_its_surface_stays_stable():
    """Spray is not held (only particles above 0.85 ρ0): holding every particle below ρ0 blew
    the 5k dam break up when its wave hit the far wall (1.8e6 m/s at 0.8 s)."""
    from engine import scenes
    sim = scenes.build("dam_break", particles=5000, solver="dfsph",
                       solver_options={"hold_surface": True})
    for _ in range(60):
        sim.step(1 / 60)
    assert np.isfinite(sim.positions).all()
    assert np.linalg.norm(sim.velocities, axis=1).max() < 15.0


def test_the_walls_push_reads_the_stored_wall_gradients_to_the_bit():
    """With pair data the walls' push reads ∇Wᵢ_b the factor pass kept; without, it computes
    them: the same state."""
    states = []
    for stored in (True, False):
        sim, _ = _still("hex", 10, wall_pressure=True, pair_data=stored)
        states.append(np.concatenate([sim.positions.ravel(), sim.velocities.ravel()]))
    assert np.array_equal(states[0], states[1])
