"""The slots of a substep that systems fill by saying which they belong to, and the frame stage.

An effect's system says ``stage = SOURCES`` (adds, removes or moves things, start of the
substep), ``FORCES`` (a non-pressure force) or ``CONSTRAINTS`` (keeps particles out of
places, right after the drift); a solver's systems take ``DIVERGENCE`` and ``PRESSURE``.
``engine.schedule.SUBSTEP`` says where each slot runs.

``stage = FRAME`` is not a slot of the substep: such a system runs once at the end of each
frame that simulated, after its last substep (triggers, splash detection: what reads the
water rather than moves it), with the frame's simulated time as its ``dt``.
"""
DIVERGENCE = "<divergence>"
PRESSURE = "<pressure>"
SOURCES = "<sources>"
FORCES = "<forces>"
CONSTRAINTS = "<constraints>"
SLOTS = (SOURCES, DIVERGENCE, FORCES, PRESSURE, CONSTRAINTS)
FRAME = "<frame>"
