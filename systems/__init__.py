"""The systems: one small esper processor per file, each handing whole arrays to its @njit
kernels. They stand on ``systems.core`` (components, kernels, neighbour grid, checks, ...)
and are listed, by name, in ``systems.registry``; ``engine`` assembles them into a
simulation. Nothing here imports ``engine``."""
