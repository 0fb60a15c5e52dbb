"""Presets: a solver with the settings that make it fast, balanced or accurate.

Pick with ``Simulation(..., preset="balanced")`` or ``scenes.build(name, preset=...)``; any
knob passed as well overrides the preset's. ``python -m demo.accuracy`` measures them (README).

=========  ======  ==========================================  ===========================
preset     solver  settings                                    for
=========  ======  ==========================================  ===========================
fast       pbf     3 Jacobi iterations, Chebyshev ρ 0.8,       game water: cheapest stable
                   relaxation 0.15, one neighbour search a
                   substep, substeps ≤ 1/120 s, at most 4
                   a frame
balanced   dfsph   1 % density, 1 % divergence, CFL 0.4,       gameplay that needs volume
                   substeps ≤ 1/120 s
accurate   dfsph   0.1 % density, 0.1 % divergence, CFL 0.2,   validation, cut-scenes
                   substeps ≤ 1/240 s
=========  ======  ==========================================  ===========================

What ``fast``'s cap means at 1/60 s frames (measured; tests/test_solvers.py checks the pool
and the cap): water slower than λ h / max_dt (0.5 × 0.1 m × 120 /s = 6 m/s at the pool's 5 cm
spacing) takes 2 substeps a frame — the game pool (``scenes.pool``, stirred at 2 m/s) takes 2
every frame, at 5,000 and at 20,000 particles. Faster water needs more, and a frame that needs
more than 4 runs in slow motion (engine.schedule): the 5,000-particle dam break (2 cm spacing,
so the CFL step is 0.5 × 0.04 m / |v|max) takes 3.6 a frame over its first 60 frames, 4 and
slow motion in every frame from the 18th on (its surge at 5–12 m/s), so those 60 frames
simulate 0.74 s and the next 60 only 0.44 s.
"""

# what ``Simulation()`` gets when neither ``solver`` nor ``preset`` is named: the game preset
# (the accuracy table, docs/performance.md: at 5,000 particles fast takes 17 ms a frame at
# 2 % density error, balanced 55 ms at 0.2 %, WCSPH 319 ms at 0.1 %). A named solver keeps
# its own defaults (SOLVER_DEFAULTS), not the preset's.
DEFAULT_PRESET = "fast"

PRESETS = {
    # relaxation 0.15 (PBF's default 1 halves each Jacobi step): measured, pool of 20,000
    # stirred: mean compression 4.7 → 3.0 %; the same pool still (6,000, 3 s): 5.2 → 2.9 %,
    # rest jitter 0.11 → 0.05 m/s, volume −4.6 → −2.5 %; dam break's fastest particle 15 → 13 m/s.
    # 3 iterations with Chebyshev ρ = 0.8 in place of 4 plain (docs/performance.md, "PBF
    # iterations"): the stirred 20k pool 2.96 → 2.46 %, a quarter fewer passes; ρ 0.9 blew up.
    # one_search: the next substep reads the solve's lists and densities (systems/pbf.py):
    # the same pool 17.31 → 14.46 ms a frame at 2.459 → 2.458 % (python -m demo.bench --one-search)
    "fast": dict(solver="pbf", cfl=0.5, max_dt=1.0 / 120.0, max_substeps=4,
                 solver_options=dict(iterations=3, relaxation=0.15, chebyshev=0.8,
                                     one_search=True)),
    "balanced": dict(solver="dfsph", cfl=0.4, max_dt=1.0 / 120.0, max_substeps=40,
                     solver_options=dict(tolerance=1.0, divergence_tolerance=1.0)),
    "accurate": dict(solver="dfsph", cfl=0.2, max_dt=1.0 / 240.0, max_substeps=400,
                     solver_options=dict(tolerance=0.1, divergence_tolerance=0.1)),
}

# what each solver uses when neither a preset nor the caller says
SOLVER_DEFAULTS = {
    "wcsph": dict(cfl=0.15, max_substeps=500, max_dt=float("inf"), min_dt=0.0),
    "dfsph": dict(cfl=0.4, max_substeps=100, max_dt=1.0 / 120.0, min_dt=1e-3),
    "pbf": dict(cfl=0.5, max_substeps=8, max_dt=1.0 / 120.0, min_dt=1e-3),
}
