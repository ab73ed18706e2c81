"""Feeding (paper Fig. 1): scoop food from a plate and bring the spoon to a person's mouth.

Context (6): the plate position ``plate_x, plate_y, plate_z`` (the food surface) and the mouth
position ``mouth_x, mouth_y, mouth_z``, m in the Panda base frame, drawn uniformly in the ranges
of :data:`CONTEXT`: the plate lies on a table in front of the robot to its right (y < 0), the
seated person's mouth is to its left (y > 0) and higher.

One demonstration (synthetic, seeded; see :mod:`scenarios.tasks.strokes` for the stroke model):

1. rest at a random start in front of the robot (not part of the context);
2. reach to above the plate, approaching from the side opposite the scoop;
3. scoop: a curling arc of radius 2.5-4 cm in a vertical plane through the plate, down to the food
   surface, forward and up, curling back over the top (the spoon turns up to hold the food); the
   scoop heads roughly towards the mouth (+- 20 degrees);
4. lift 12-18 cm, carry the food over a slightly raised midpoint to 5-8 cm in front of the mouth
   and move straight in to the mouth (the motion ends at the mouth).

Human variability: start, scoop radius, heading and arc angles, lift height, midpoint, approach
distance, 0.6-1.2 cm jitter on free via points, stroke timing and overlaps, rests of 0.2-0.5 s at
both ends, and 0.5 mm sensor noise at 35 Hz. A demonstration lasts 5-7 s (170-250 samples).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from scenarios.demos.container import Demos, check_n_demos, scene_box
from scenarios.tasks.contexts import ContextComponent, ContextSpec
from scenarios.tasks.strokes import StrokePlan, horizontal_direction, plan_strokes, synthesize

#: The context, in the order of ``--context``: plate on the table to the robot's right, the
#: seated person's mouth to its left and higher (m, Panda base frame).
CONTEXT = ContextSpec((
    ContextComponent("plate_x", "m", 0.45, 0.57, "plate (food surface), distance ahead"),
    ContextComponent("plate_y", "m", -0.25, -0.08, "plate, to the left (+) / right (-)"),
    ContextComponent("plate_z", "m", 0.13, 0.20, "plate, height of the food surface"),
    ContextComponent("mouth_x", "m", 0.40, 0.55, "mouth, distance ahead"),
    ContextComponent("mouth_y", "m", 0.15, 0.27, "mouth, to the left (+) / right (-)"),
    ContextComponent("mouth_z", "m", 0.42, 0.56, "mouth, height"),
))
CONTEXT_NAMES = CONTEXT.names
_START_LOW, _START_HIGH = np.array([0.33, -0.10, 0.35]), np.array([0.45, 0.10, 0.50])
_UP = np.array([0.0, 0.0, 1.0])
_TOWARD_PERSON = np.array([0.0, 1.0, 0.0])


@dataclass(frozen=True)
class FeedingScenario:
    """Scoop at a plate, then feed a mouth; context = plate and mouth positions (m).

    Parameters
    ----------
    rate : float
        Hz, sampling rate of the recorded demonstrations.
    noise_std : float
        m, sensor noise.
    default_n_demos : int
        Size of the set when ``demos()`` is called without ``n_demos``.
    """

    name: str = "feeding"
    description: str = "scoop food from a plate (curling scoop) and bring it to a mouth"
    duration: float = 5.8
    # n_basis resolves the shortest strokes: RBFs spaced by their width fit clean demos to < 5 mm.
    model_defaults: dict = field(
        default_factory=lambda: {"n_basis": 30, "n_chunks": 12}, hash=False, compare=False
    )
    rate: float = 35.0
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
        """The plate and mouth positions, :data:`CONTEXT`."""
        return CONTEXT

    def context_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``((6,), (6,))`` m, the box of valid plate and mouth positions."""
        return CONTEXT.bounds()

    def sample_context(self, rng: np.random.Generator) -> np.ndarray:
        """A valid ``(6,)`` context drawn uniformly in :meth:`context_bounds`."""
        return CONTEXT.sample(rng)

    def scene(self, context: np.ndarray | None = None) -> list[dict]:
        """Table, plate and a head at the mouth; ``context`` None gives the centre of the bounds."""
        if context is None:
            context = np.mean(self.context_bounds(), axis=0)
        plate, mouth = np.asarray(context[:3], float), np.asarray(context[3:], float)
        table_top = plate[2] - 0.01
        return [
            scene_box(
                "table", (0.25, 0.45, table_top / 2), (0.55, 0.0, table_top / 2), (0.6, 0.45, 0.3)
            ),
            scene_box("plate", (0.09, 0.09, 0.005), plate - [0, 0, 0.005], (0.95, 0.95, 0.95)),
            scene_box("head", (0.07, 0.08, 0.10), mouth + [0.0, 0.09, 0.03], (0.9, 0.75, 0.6)),
        ]


def _plan(context: np.ndarray, rng: np.random.Generator) -> StrokePlan:
    plate, mouth = context[:3], context[3:]
    start = rng.uniform(_START_LOW, _START_HIGH)
    heading = horizontal_direction(mouth - plate, _TOWARD_PERSON)
    angle = np.arctan2(heading[1], heading[0]) + np.deg2rad(20.0) * rng.uniform(-1, 1)
    forward = np.array([np.cos(angle), np.sin(angle), 0.0])
    radius = rng.uniform(0.025, 0.04)
    centre = plate + radius * _UP
    # Arc angles from the bottom: -90 enters behind the food, 0 touches it, 140 curls back over.
    alphas = np.deg2rad(np.array([-90.0, -45.0, 0.0, 45.0, 90.0, 140.0]) + rng.normal(0, 6, 6))
    alphas[2] = 0.0
    scoop = centre + radius * (np.sin(alphas)[:, None] * forward - np.cos(alphas)[:, None] * _UP)
    approach = plate - 1.3 * radius * forward + rng.uniform(0.06, 0.10) * _UP
    lift = plate + 0.5 * radius * forward + rng.uniform(0.12, 0.18) * _UP
    lift = lift + rng.normal(0, 0.008, 3)
    in_front = mouth - rng.uniform(0.05, 0.08) * _TOWARD_PERSON + rng.normal(0, 0.006, 3)
    midpoint = 0.5 * (lift + in_front) + rng.uniform(0.02, 0.06) * _UP
    midpoint = midpoint + rng.normal(0, 0.012, 3) * [1.0, 1.0, 0.3]
    via = np.vstack([start, approach, scoop, lift, midpoint, in_front, mouth])
    # Junctions: reach|approach, approach|scoop, 4 inside the scoop, scoop|lift, lift|mid, ...;
    # little overlap at the bottom of the scoop so that the spoon reaches the food.
    overlap = np.array([0.45, 0.4, 0.5, 0.3, 0.5, 0.5, 0.4, 0.45, 0.45, 0.3])
    return plan_strokes(via, rng, mean_speed=0.25, base_duration=0.25, overlap=overlap)


FEEDING = FeedingScenario()
