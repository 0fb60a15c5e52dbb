"""Frame budget: the stepper fits the water's simulation time into a game's milliseconds.

``Simulation(budget_ms=8.0)``, or ``sim.budget_ms = 8.0`` at any time (``None`` turns it off).
Each frame, before its substeps, the budget picks a **quality level** from the solver's ladder
(``quality_ladder()`` of its settings component; level 0 is the settings as configured):

* PBF: one Jacobi iteration fewer a level, plain Jacobi, down to two (fewer, or two with
  Chebyshev, stirred the pool up: systems/pbf.py's ``quality_ladder``);
* DFSPH: both tolerances doubled a level, three times (×8), never above 3 %, and at least one
  iteration a solve where two were asked;
* WCSPH has no iteration to give up: one level.

What that buys is little today, because most of a substep is not iterations (grid, density,
XSPH, PBF's second grid on x*): on the stirred pool PBF's level 1 costs 0.86 of level 0,
DFSPH's cheapest 0.96 of ``balanced`` (already at its two-iteration minimum) and twice
``accurate``'s tolerance 0.81 of it. A budget below that floor is overrun every frame, and
``last_step`` says so (``python -m demo.bench --budget MS``, docs/performance.md).

It takes the first level whose predicted cost, substeps × ms per substep, fits 90 % of the
budget, and the cheapest where none does: that frame goes over the budget. Two ways to be
cheaper were measured and left out, both on the stirred pool, because each made the water
dearer:

* slowing the water down (fewer substeps than the frame's time needs, as ``max_substeps``
  does): at 5,000 particles and 8 ms it ran at 62 % of real time. Water run slower is stirred
  harder, moves faster, needs more substeps a frame (5–6 where it had needed 2), and is capped
  harder still;
* substeps longer than ``max_dt``, up to the CFL and force limits (the stirrer's 1/60 s: one
  substep a frame where ``fast`` takes two): the water then moved fast enough to need four a
  frame by the CFL, and the 8,000-particle pool took 15.2 ms a frame where it had taken 10.7.

The prediction: ms per substep at each level. The first frame measured sets every level's from
the ladder's relative costs; after that each frame moves its own level's estimate 0.3 of the
way to what it measured (a spike counts as at most 1.5 × the estimate), and scales every other
level's by the same factor. So a level once visited keeps what was measured of it relative to
the others (a relative cost that guessed wrong is corrected, and a frame at a cheap level does
not make the dear ones look dearer than they are), and a change that costs every level alike
(particles added, a kernel compiling) moves them all. The very first frame is left out: on a
cold cache it compiles every kernel.

What a frame gave up is in ``last_step``: ``quality`` (its level) and ``density_error`` (the
solver's mean density error after the frame's last substep, %; NaN for WCSPH, which has none).

Decisions come from the clock, so they are no function of the state. A recording
(engine/replay.py) writes each frame's level into its ``step`` call, and a replay repeats
them (``sim.step(dt, quality=...)``, which a game may call too).
A level's settings hold for its frame only: after it the solver's settings are those configured
again, so a snapshot never holds a degraded setting. The budget itself belongs to the game's
machine, not to the water's state: a snapshot leaves it out.
"""
import math
from dataclasses import dataclass, field

from systems.core import checks

MARGIN = 0.9          # plan to 90 % of the budget: the frame's substep count is a prediction
WEIGHT = 0.3          # of each new frame in the running ms-per-substep average
SPIKE = 1.5           # a frame counts as at most this many times the estimate


@dataclass
class FrameBudget:
    """The budget (ms, or None: off), the solver's ladder and the running cost estimate."""
    budget_ms: float | None = None
    estimate: list = field(default_factory=list)     # ms per substep at each level; []: none yet
    frames_seen: int = 0
    # [(solver settings to set, relative cost per substep)], level 0 first: read
    # from the configured settings at each frame's start, so a setting the game changes
    # between frames is the new level 0
    ladder: list = field(default_factory=list)

    def set(self, ms: float | None):
        """The budget in ms (a positive number), or None: off."""
        self.budget_ms = None if ms is None else checks.number("budget_ms", ms, positive=True)

    def levels(self, settings) -> list:
        """The ladder of ``settings`` (a solver's settings component, or None) as it is now."""
        make = getattr(settings, "quality_ladder", None)
        ladder = make() if make is not None else [({}, 1.0)]
        if [c for _, c in ladder] != [c for _, c in self.ladder]:
            self.estimate = []              # another ladder: what was learnt is of the old one
        self.ladder = ladder
        return ladder

    def ms_per_substep(self, level: int) -> float:
        return self.estimate[level]

    def plan(self, substeps: int, cap: int) -> int:
        """The level for a frame predicted to take ``substeps`` substeps, at most ``cap``: the
        first level that fits, else the cheapest."""
        if self.budget_ms is None or not self.estimate:
            return 0
        target = MARGIN * self.budget_ms
        for level in range(len(self.ladder)):
            if min(substeps, cap) * self.ms_per_substep(level) <= target:
                return level
        return len(self.ladder) - 1

    def apply(self, settings, level: int):
        """Set ``settings`` to the ladder's ``level``."""
        for key, value in self.ladder[level][0].items():
            setattr(settings, key, value)

    def learn(self, level: int, ms: float, substeps: int):
        """Fold a frame's measured ``ms`` over ``substeps`` substeps at ``level`` into the
        estimates."""
        if substeps == 0 or not math.isfinite(ms):
            return
        self.frames_seen += 1
        if self.frames_seen == 1:       # the first frame compiles: not a cost
            return
        observed = ms / substeps
        if not self.estimate:
            unit = observed / self.ladder[level][1]
            self.estimate = [unit * cost for _, cost in self.ladder]
            return
        old = self.estimate[level]
        new = (1.0 - WEIGHT) * old + WEIGHT * min(observed, SPIKE * old)
        self.estimate = [e * new / old for e in self.estimate]
        self.estimate[level] = new
