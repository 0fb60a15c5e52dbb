"""The floor every system stands on: the ECS components that hold particle data, the SPH
kernels, the neighbour grid, argument checks, materials, particle rows, the rest lattice,
boundary sampling, the numba runtime settings and the schedule's stage names.

Nothing in this package imports a system or the engine; ``runtime`` is imported first so that
the OpenMP environment is set before numba starts its threads.
"""
from . import runtime  # noqa: F401  (first: sets the OpenMP environment before numba starts)
