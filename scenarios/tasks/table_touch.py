"""Table touch (paper Figs. 2-3): from a random start, touch a table at a point, end at a point.

Context (6): the touch point ``touch_x, touch_y, touch_z`` (on the table top, whose height varies)
and the end point ``end_x, end_y, end_z``, m in the Panda base frame, drawn uniformly in
the ranges of :data:`CONTEXT`.

One demonstration (synthetic, seeded; see :mod:`scenarios.tasks.strokes` for the stroke model):

1. rest at a random start high in front of the robot (not part of the context);
2. move down towards the touch point through a wandering midpoint (1-4 cm above the straight
   line, 2.5 cm lateral spread), to 5-9 cm above and 3-6 cm before the touch point;
3. come down onto the table and touch it: the hand briefly (almost) stops at the touch point;
4. lift off 5-9 cm, leaning 2-5 cm towards the end point, and move to the end point, where the
   motion ends.

Human variability: start, midpoint, approach and lift-off points, stroke timing and overlaps,
rests of 0.2-0.5 s at both ends, and 0.5 mm sensor noise at 40 Hz. A demonstration lasts
3.5-7 s (135-280 samples).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from scenarios.demos.container import Demos, check_n_demos, scene_box
from scenarios.tasks.contexts import ContextComponent, ContextSpec
from scenarios.tasks.strokes import StrokePlan, horizontal_direction, plan_strokes, synthesize

#: The context, in the order of ``--context``: the touch point on the table top (whose height
#: varies) and the end point above it (m, Panda base frame).
CONTEXT = ContextSpec((
    ContextComponent("touch_x", "m", 0.42, 0.60, "touch point on the table, distance ahead"),
    ContextComponent("touch_y", "m", -0.25, 0.25, "touch point, to the left (+) / right (-)"),
    ContextComponent("touch_z", "m", 0.12, 0.22, "touch point, height of the table top"),
    ContextComponent("end_x", "m", 0.35, 0.55, "end point, distance ahead"),
    ContextComponent("end_y", "m", -0.28, 0.28, "end point, to the left (+) / right (-)"),
    ContextComponent("end_z", "m", 0.45, 0.60, "end point, height"),
))
CONTEXT_NAMES = CONTEXT.names
_START_LOW, _START_HIGH = np.array([0.35, -0.28, 0.45]), np.array([0.55, 0.28, 0.62])
_UP = np.array([0.0, 0.0, 1.0])
_AHEAD = np.array([1.0, 0.0, 0.0])


@dataclass(frozen=True)
class TableTouchScenario:
    """Touch a table at a point and end at another; context = touch and end points (m).

    Parameters
    ----------
    rate : float
        Hz, sampling rate of the recorded demonstrations.
    noise_std : float
        m, sensor noise.
    default_n_demos : int
        Size of the set when ``demos()`` is called without ``n_demos``.
    """

    name: str = "table-touch"
    description: str = "from a random start, touch a table at a point and end at a point"
    duration: float = 4.8
    # n_basis resolves the shortest strokes: RBFs spaced by their width fit clean demos to < 5 mm.
    model_defaults: dict = field(
        default_factory=lambda: {"n_basis": 25, "n_chunks": 8}, hash=False, compare=False
    )
    rate: float = 40.0
    noise_std: float = 5e-4
    default_n_demos: int = 20

    def demos(self, n_demos: int | None = None, rng: np.random.Generator | None = None) -> Demos:
        """``n_demos`` seeded demonstrations, each with its (6,) context (see module docstring)."""
        return synthesize(
            check_n_demos(n_demos, self.default_n_demos),
            rng,
            plan_demo=_plan,
            draw_context=self.sample_context,
            context_names=CONTEXT_NAMES,
            rate=self.rate,
            noise_std=self.noise_std,
        )

    def context_spec(self) -> ContextSpec:
        """The touch and end points, :data:`CONTEXT`."""
        return CONTEXT

    def context_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``((6,), (6,))`` m, the box of valid touch and end points."""
        return CONTEXT.bounds()

    def sample_context(self, rng: np.random.Generator) -> np.ndarray:
        """A valid ``(6,)`` context drawn uniformly in :meth:`context_bounds`."""
        return CONTEXT.sample(rng)

    def scene(self, context: np.ndarray | None = None) -> list[dict]:
        """The table (its top at the touch height) and a small marker at the end point."""
        if context is None:
            context = np.mean(self.context_bounds(), axis=0)
        touch, end = np.asarray(context[:3], float), np.asarray(context[3:], float)
        return [
            scene_box(
                "table", (0.25, 0.4, touch[2] / 2), (0.55, 0.0, touch[2] / 2), (0.6, 0.45, 0.3)
            ),
            scene_box("touch_mark", (0.015, 0.015, 0.001), touch + [0, 0, 0.001], (0.8, 0.1, 0.1)),
            scene_box("end_mark", (0.01, 0.01, 0.01), end, (0.1, 0.6, 0.1)),
        ]


def _plan(context: np.ndarray, rng: np.random.Generator) -> StrokePlan:
    touch, end = context[:3], context[3:]
    start = rng.uniform(_START_LOW, _START_HIGH)
    inward = horizontal_direction(touch - start, _AHEAD)
    outward = horizontal_direction(end - touch, _AHEAD)
    approach = touch - rng.uniform(0.03, 0.06) * inward + rng.uniform(0.05, 0.09) * _UP
    side = np.cross(_UP, inward)
    wander = 0.5 * (start + approach) + rng.normal(0, 0.025) * side
    wander = wander + rng.uniform(0.01, 0.04) * _UP
    lift = touch + rng.uniform(0.02, 0.05) * outward + rng.uniform(0.05, 0.09) * _UP
    via = np.vstack([start, wander, approach, touch, lift, end])
    # The junction at the touch point has no overlap: the hand stops on the table.
    overlap = np.array([0.45, 0.35, 0.0, 0.35])
    return plan_strokes(
        via, rng, mean_speed=0.24, base_duration=0.25, overlap=overlap, overlap_jitter=0.05
    )


TABLE_TOUCH = TableTouchScenario()
