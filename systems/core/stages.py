"""The slots of a substep that systems fill by saying which they belong to.

An effect's system says ``stage = SOURCES`` (adds, removes or moves things, start of the
substep), ``FORCES`` (a non-pressure force) or ``CONSTRAINTS`` (keeps particles out of
places, right after the drift); a solver's systems take ``DIVERGENCE`` and ``PRESSURE``.
``engine.schedule.SUBSTEP`` says where each slot runs.
"""
DIVERGENCE = "<divergence>"
PRESSURE = "<pressure>"
SOURCES = "<sources>"
FORCES = "<forces>"
CONSTRAINTS = "<constraints>"
SLOTS = (SOURCES, DIVERGENCE, FORCES, PRESSURE, CONSTRAINTS)
