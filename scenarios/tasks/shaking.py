"""Shaking (paper Figs. 10-11): several back-and-forth curls whose plane turns from one to the next.

The person holds an object and shakes it ``n_cycles`` times (3 by default) about a centre in front
of the robot. Cycle ``i`` is a flat loop (a rounded ellipse with semi-axes ``A`` = 6-8 cm along
the shaking direction ``u_i`` and ``B`` = 2.5-4 cm across it along ``v_i``). The shaking direction
turns about the vertical by 20-35 degrees per cycle and the loop plane tilts by 10-25 degrees per
cycle, so consecutive curls lie in different planes. The motion starts and ends at rest 10-15 cm
below the centre and 4-8 cm closer to the robot.

Context (default): the centre ``centre_x, centre_y, centre_z`` (m), drawn uniformly in the ranges
of :data:`CONTEXT`: the person shakes about a place that is known ("shake here"), as feeding's
plate and mouth and table-touch's points are known. With ``centre_as_context=False`` there is no
context and the centre varies by +-2 cm about a nominal one between demonstrations, unexplained
("shake about here"); that variant's writhe cannot be targeted (its demonstrations pass within
millimetres of any axis through the loops, so their writhe jumps with the side they pass on;
docs/design.md, Writhe targeting).

Human variability: centre, start and end points, amplitudes (plus 10 % per cycle), turning and
tilting rates, quarter-loop angles (+-8 degrees), stroke timing and overlaps, rests of 0.2-0.5 s
at both ends, and 0.5 mm sensor noise at 40 Hz (synthetic, seeded; see
:mod:`scenarios.tasks.strokes`). A demonstration lasts 5-6.5 s (195-260 samples).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from scenarios.demos.container import Demos, check_n_demos, scene_box
from scenarios.errors import ScenarioInputError
from scenarios.tasks.contexts import ContextComponent, ContextSpec
from scenarios.tasks.strokes import StrokePlan, plan_strokes, synthesize

#: The context (``centre_as_context=True``, the default), in the order of ``--context``: the
#: centre the object is shaken about (m, Panda base frame).
CONTEXT = ContextSpec((
    ContextComponent("centre_x", "m", 0.46, 0.52, "shaking centre, distance ahead"),
    ContextComponent("centre_y", "m", -0.12, 0.12, "shaking centre, to the left (+) / right (-)"),
    ContextComponent("centre_z", "m", 0.35, 0.50, "shaking centre, height"),
))
CONTEXT_NAMES = CONTEXT.names
_NOMINAL_CENTRE = np.array([0.49, 0.0, 0.42])
_UNEXPLAINED_SPREAD = 0.02
_UP = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class ShakingScenario:
    """Oscillatory shaking: back-and-forth curls changing plane.

    Parameters
    ----------
    n_cycles : int
        Number of shaking cycles (the same in every demonstration, as instructed).
    centre_as_context : bool
        If True (default) the shaking centre (3,) (m) is the context; if False there is no
        context and the centre varies by +-2 cm between demonstrations, unexplained.
    rate : float
        Hz, sampling rate of the recorded demonstrations.
    noise_std : float
        m, sensor noise.
    default_n_demos : int
        Size of the set when ``demos()`` is called without ``n_demos``.
    """

    name: str = "shaking"
    description: str = "shake an object: back-and-forth curls whose plane turns"
    duration: float = 5.6
    # n_basis resolves the shortest strokes: RBFs spaced by their width fit clean demos to < 5 mm.
    model_defaults: dict = field(
        default_factory=lambda: {"n_basis": 40, "n_chunks": 16}, hash=False, compare=False
    )
    n_cycles: int = 3
    centre_as_context: bool = True
    rate: float = 40.0
    noise_std: float = 5e-4
    default_n_demos: int = 20

    def __post_init__(self) -> None:
        if isinstance(self.n_cycles, bool) or not isinstance(self.n_cycles, int):
            raise ScenarioInputError(f"n_cycles must be an int, got {self.n_cycles!r}")
        if not 1 <= self.n_cycles <= 5:
            raise ScenarioInputError(f"n_cycles must be in 1..5 (duration), got {self.n_cycles}")

    def demos(self, n_demos: int | None = None, rng: np.random.Generator | None = None) -> Demos:
        """``n_demos`` seeded demonstrations (with the (3,) centre as context if configured)."""
        return synthesize(
            check_n_demos(n_demos, self.default_n_demos),
            rng,
            plan_demo=self._plan,
            draw_context=self.sample_context,
            context_names=CONTEXT_NAMES if self.centre_as_context else (),
            rate=self.rate,
            noise_std=self.noise_std,
        )

    def context_spec(self) -> ContextSpec | None:
        """The shaking centre, :data:`CONTEXT`, or None without context."""
        return CONTEXT if self.centre_as_context else None

    def context_bounds(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``((3,), (3,))`` m, the box of valid centres, or None without context."""
        return CONTEXT.bounds() if self.centre_as_context else None

    def sample_context(self, rng: np.random.Generator) -> np.ndarray | None:
        """A valid ``(3,)`` centre drawn uniformly in :meth:`context_bounds`, or None."""
        return CONTEXT.sample(rng) if self.centre_as_context else None

    def scene(self, context: np.ndarray | None = None) -> list[dict]:
        """A small marker at the (nominal or given) shaking centre."""
        centre = _NOMINAL_CENTRE if context is None else np.asarray(context, float)
        return [scene_box("centre_mark", (0.01, 0.01, 0.01), centre, (0.2, 0.3, 0.8))]

    def _plan(self, context: np.ndarray | None, rng: np.random.Generator) -> StrokePlan:
        if context is None:
            centre = _NOMINAL_CENTRE + rng.uniform(-_UNEXPLAINED_SPREAD, _UNEXPLAINED_SPREAD, 3)
        else:
            centre = context
        start = centre + [
            -rng.uniform(0.04, 0.08),
            rng.uniform(-0.06, 0.06),
            -rng.uniform(0.1, 0.15),
        ]
        end = centre + [-rng.uniform(0.04, 0.08), rng.uniform(-0.06, 0.06), -rng.uniform(0.1, 0.15)]
        semi_a, semi_b = rng.uniform(0.06, 0.08), rng.uniform(0.025, 0.04)
        turn = np.deg2rad(rng.uniform(-10, 10) + rng.uniform(20, 35) * np.arange(self.n_cycles))
        tilt = np.deg2rad(rng.uniform(-10, 10) + rng.uniform(10, 25) * np.arange(self.n_cycles))
        loops = []
        for i in range(self.n_cycles):
            u = np.array([np.sin(turn[i]), np.cos(turn[i]), 0.0])
            v = np.cos(tilt[i]) * _UP + np.sin(tilt[i]) * np.cross(_UP, u)
            a, b = np.array([semi_a, semi_b]) * rng.uniform(0.9, 1.1, 2)
            theta = np.deg2rad(90.0 * np.arange(4) + rng.uniform(-8, 8, 4))
            loops.append(centre + a * np.cos(theta)[:, None] * u + b * np.sin(theta)[:, None] * v)
        loops = np.vstack(loops)
        # Close the last loop where it began before leaving for the rest point.
        via = np.vstack([start, loops, loops[-4], end])
        overlap = np.full(via.shape[0] - 2, 0.45)
        overlap[[0, -1]] = 0.3
        return plan_strokes(via, rng, mean_speed=0.27, base_duration=0.2, overlap=overlap)


SHAKING = ShakingScenario()
