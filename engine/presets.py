"""Presets: a solver with the settings that make it fast, balanced or accurate.

Pick with ``Simulation(..., preset="balanced")`` or ``scenes.build(name, preset=...)``; any
knob passed as well overrides the preset's. ``python -m demo.accuracy`` measures them (README).

=========  ======  ==========================================  ===========================
preset     solver  settings                                    for
=========  ======  ==========================================  ===========================
fast       pbf     4 Jacobi iterations, relaxation 0.15,       game water: cheapest stable
                   ≤ 2 substeps a frame
balanced   dfsph   1 % density, 1 % divergence, CFL 0.4        gameplay that needs volume
accurate   dfsph   0.1 % density, 0.1 % divergence, CFL 0.2    validation, cut-scenes
=========  ======  ==========================================  ===========================
"""

PRESETS = {
    # relaxation 0.15 (PBF's default 1 halves each Jacobi step): measured, pool of 20,000
    # stirred: mean compression 4.7 → 3.0 %; the same pool still (6,000, 3 s): 5.2 → 2.9 %,
    # rest jitter 0.11 → 0.05 m/s, volume −4.6 → −2.5 %; dam break's fastest particle 15 → 13 m/s
    "fast": dict(solver="pbf", cfl=0.5, max_dt=1.0 / 120.0, max_substeps=4,
                 solver_options=dict(iterations=4, relaxation=0.15)),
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
