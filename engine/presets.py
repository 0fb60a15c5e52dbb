"""Presets: a solver with the settings that make it fast, balanced or accurate.

Pick with ``Simulation(..., preset="balanced")`` or ``scenes.build(name, preset=...)``; any
knob passed as well overrides the preset's. ``python -m demo.accuracy`` measures them (README).

=========  ======  ==========================================  ===========================
preset     solver  settings                                    for
=========  ======  ==========================================  ===========================
fast       pbf     4 Jacobi iterations, ≤ 2 substeps a frame   game water: cheapest stable
balanced   dfsph   1 % density, 1 % divergence, CFL 0.4        gameplay that needs volume
accurate   dfsph   0.1 % density, 0.1 % divergence, CFL 0.2    validation, cut-scenes
=========  ======  ==========================================  ===========================
"""

PRESETS = {
    "fast": dict(solver="pbf", cfl=0.5, max_dt=1.0 / 120.0, max_substeps=4,
                 solver_options=dict(iterations=4)),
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
