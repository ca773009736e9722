"""A crowd (section ``[scene.crowd]``): ``count`` extra people walking random loops near the
target, drawn from the run's seed, so the crowd's size can be swept without writing every
person's route by hand.

Each walker loops through ``waypoints`` points drawn uniformly over ``area`` (by default the
box round the target's path, ``margin`` wider on every side), at a speed drawn from
``speed``, pausing up to ``pause_max`` at each point. Routes are scripted like those of
``[[scene.people]]`` (they cross everyone's paths, they wait for the robot) and come after
them in id order. No route starts within ``keep_out`` of the target or the robot at t = 0.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field, StrictFloat, StrictInt, model_validator
from pydantic.dataclasses import dataclass

from stereotrack.sim.params import PARAMS
from stereotrack.sim.worlds.protocol import TargetPath
from stereotrack.sim.worlds.targets import PolylinePath

Box = tuple[StrictFloat, StrictFloat, StrictFloat, StrictFloat]

_SPAN = 120.0  # [s] of the target's path sampled for the default area
_TRIES = 200  # draws of a start point before giving up on keep_out


@dataclass(frozen=True, config=PARAMS)
class CrowdParams:
    """Random walkers added to the scene; ``count`` 0 (the default) adds none."""

    count: StrictInt = Field(0, ge=0, le=64, description="[-] walkers; 0 = none")
    area: Box | None = Field(
        None, description="[m] [x_min, y_min, x_max, y_max], world; None: round the target's path"
    )
    margin: StrictFloat = Field(1.5, ge=0, description="[m] the default area beyond the path")
    waypoints: StrictInt = Field(4, ge=2, le=32, description="[-] points per walker's loop")
    speed: tuple[StrictFloat, StrictFloat] = Field(
        (0.6, 1.3), description="[m/s] [slowest, fastest] walking speed"
    )
    pause_max: StrictFloat = Field(3.0, ge=0, description="[s] longest pause at a point")
    keep_out: StrictFloat = Field(
        1.0, ge=0, description="[m] no walker starts this near the target or the robot"
    )

    @model_validator(mode="after")
    def _ranges(self) -> CrowdParams:
        lo, hi = self.speed
        if not 0 < lo <= hi:
            raise ValueError(
                f"speed: expected [slowest, fastest] with 0 < slowest <= fastest, got [{lo}, {hi}]"
            )
        if self.area is not None:
            x0, y0, x1, y1 = self.area
            if not (x0 < x1 and y0 < y1):
                raise ValueError(
                    f"area: expected [x_min, y_min, x_max, y_max], got {list(self.area)}"
                )
        return self


def crowd_area(params: CrowdParams, target: TargetPath) -> tuple[float, float, float, float]:
    """The area walkers roam: ``params.area``, or the box round the target's first
    :data:`_SPAN` seconds widened by ``params.margin``."""
    if params.area is not None:
        return params.area
    xs, ys = zip(*(target.position(t) for t in np.linspace(0.0, _SPAN, 241)), strict=True)
    m = params.margin
    return min(xs) - m, min(ys) - m, max(xs) + m, max(ys) + m


def crowd_routes(
    params: CrowdParams,
    target: TargetPath,
    robot_xy: tuple[float, float],
    rng: np.random.Generator,
) -> list[PolylinePath]:
    """``params.count`` looping routes drawn from ``rng`` (see the module docstring)."""
    x0, y0, x1, y1 = crowd_area(params, target)
    avoid = (target.position(0.0), robot_xy)
    routes = []
    for _ in range(params.count):
        for _ in range(_TRIES):
            start = (rng.uniform(x0, x1), rng.uniform(y0, y1))
            if all(math.dist(start, p) >= params.keep_out for p in avoid):
                break
        rest = np.column_stack(
            [rng.uniform(x0, x1, params.waypoints - 1), rng.uniform(y0, y1, params.waypoints - 1)]
        )
        points = [start, *map(tuple, rest)]
        speed = float(rng.uniform(*params.speed))
        pauses = rng.uniform(0.0, params.pause_max, params.waypoints)
        pauses[0] = 0.0  # set off at once
        routes.append(
            PolylinePath(
                waypoints=[(float(x), float(y)) for x, y in points],
                speed=speed,
                pauses=[float(p) for p in pauses],
                loop=True,
            )
        )
    return routes
