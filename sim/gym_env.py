"""A Gymnasium environment of a scenario: an agent instead of the high-level controllers.

``gymnasium.make("stereotrack.sim.gym_env:stereotrack/Follow-v0", scenario="follow_circle",
world="model", perception="noisy")`` (importing this module registers the id). One step is one
perception period: the agent's action (v_ref [m/s], ω_ref [rad/s]) goes to the run's PD speed
loop (eq. 19–20), which holds it until the next camera frame, exactly as the scenario's own
controller's references are held in ``stereotrack run``.

* Observation (float64, 8): ``[valid, x, y, v, ω, odom_x, odom_y, odom_θ]`` — whether the target
  is seen, its estimate in the robot frame [m] (0 when not seen), the robot's encoder velocity
  and its odometry pose. ``info["observation"]`` holds the same as an
  :class:`~stereotrack.control.observation.Observation` (with the tracker's people), which is
  what a controller of ``controller.kind`` takes.
* Action: (v_ref, ω_ref) within the span the paper's fuzzy controllers command (the ends of the
  scenario's distance and angle maps); actions outside are clipped to it.
* Reward per step: −|e_d| − ``bearing_weight``·|e_φ| from the true errors (eq. 15–16 against
  the world's ground truth, [m] and [rad]), and −``lost_penalty`` when perception does not have
  the target: the distance kept, the person kept in front, the person kept in sight.
* The episode is truncated at the scenario's duration and terminated when the robot touches a
  person (the PyBullet world's contacts, the people model world's body radii).

``reset(seed=s)`` runs the scenario with seed ``s``, so the same seed gives the same episode;
without a seed the first episode runs with the scenario's own seed and each later one with a
seed drawn from the environment's generator (seeded by the last seed given).
``env.unwrapped.result`` is the finished run's :class:`~stereotrack.sim.results.RunResult`
(with its trajectory).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces

from stereotrack.control.errors import to_robot_frame, tracking_errors
from stereotrack.control.follower import output_span
from stereotrack.control.observation import Observation
from stereotrack.sim import build, runner
from stereotrack.sim.config import load_scenario
from stereotrack.sim.results import COL, MODE_CODES, RunResult

ENV_ID = "stereotrack/Follow-v0"

_TRACK, _SEARCH = MODE_CODES["track"], MODE_CODES["search"]


class FollowEnv(gymnasium.Env):
    """A scenario as an environment (see the module docstring).

    Args:
        scenario: a shipped scenario name or a path to a scenario file.
        world, perception: overrides of the scenario's (None: its own).
        overrides: more ``--set``-style ``key=value`` strings.
        bearing_weight: [m/rad] weight of |e_φ| in the reward.
        lost_penalty: reward lost per step without the target in sight.
    """

    metadata: ClassVar[dict] = {"render_modes": []}

    def __init__(
        self,
        scenario: str = "follow_circle",
        world: str | None = None,
        perception: str | None = None,
        overrides: Sequence[str] = (),
        bearing_weight: float = 0.5,
        lost_penalty: float = 1.0,
    ) -> None:
        sets = list(overrides)
        if world is not None:
            sets.append(f"world={world!r}")
        if perception is not None:
            sets.append(f"perception={perception!r}")
        self.config = load_scenario(scenario, sets)
        self.bearing_weight, self.lost_penalty = float(bearing_weight), float(lost_penalty)
        c = self.config.controller
        spans = [output_span(build.load_controller(c.distance_fis, "distance_fis")),
                 output_span(build.load_controller(c.angle_fis, "angle_fis"))]  # fmt: skip
        self.action_space = spaces.Box(
            low=np.array([spans[0][0], spans[1][0]]),
            high=np.array([spans[0][1], spans[1][1]]),
            dtype=np.float64,
        )
        low = np.full(8, -np.inf)
        high = np.full(8, np.inf)
        low[0], high[0] = 0.0, 1.0
        self.observation_space = spaces.Box(low=low, high=high, dtype=np.float64)
        self._steps = None
        self._parts = None
        self._obs: Observation | None = None
        self._contacts = 0
        self._episodes = 0
        self.result: RunResult | None = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is None and not self._episodes:
            seed = self.config.seed  # the first episode: the scenario's own seed
        super().reset(seed=seed)
        self._close_run()
        if seed is None:  # later episodes: seeds drawn from the environment's generator
            seed = int(self.np_random.integers(0, 2**31 - 1))
        self._episodes += 1
        cfg = self.config.model_copy(update={"seed": int(seed)})
        self._parts = build.build(cfg)
        self._steps = runner.loop(self._parts, keep_trajectory=True)
        self._contacts = 0
        self.result = None
        self._obs = next(self._steps)
        return self._array(self._obs), {"observation": self._obs}

    def step(self, action):
        if self._steps is None:
            raise RuntimeError("step() before reset()")
        a = np.asarray(action, dtype=np.float64).reshape(2)
        if not np.isfinite(a).all():
            raise ValueError(f"step: a non-finite action {a.tolist()!r}")
        a = np.clip(a, self.action_space.low, self.action_space.high)
        v_ref, omega_ref = float(a[0]), float(a[1])
        obs = self._obs
        if obs.valid:
            c = self.config.controller
            e_d, e_phi = tracking_errors(obs.x, obs.y, c.d_d, c.phi_d)
            decision = (v_ref, omega_ref, e_d, e_phi, _TRACK)
        else:
            decision = (v_ref, omega_ref, math.nan, math.nan, _SEARCH)
        truncated = False
        try:
            self._obs = self._steps.send(decision)
        except StopIteration as done:
            self.result = done.value
            self._steps = None
            truncated = True
        reward, touched = self._reward()
        info = {"observation": self._obs}
        return self._array(self._obs), reward, touched, truncated, info

    def close(self) -> None:
        self._close_run()

    # ------------------------------------------------------------------ internals
    def _reward(self) -> tuple[float, bool]:
        """The reward at the new frame (true errors, target in sight) and whether the robot
        has touched someone since the last step."""
        world, c = self._parts.world, self.config.controller
        if self.result is None:
            x, y, th = world.robot_pose()
            xr, yr = to_robot_frame(*world.target_position(), x, y, th)
        else:  # the run is over and its world closed: its last row
            xr, yr = self.result.data[-1, COL["true_x"]], self.result.data[-1, COL["true_y"]]
        e_d, e_phi = tracking_errors(xr, yr, c.d_d, c.phi_d)
        reward = -abs(e_d) - self.bearing_weight * abs(e_phi)
        if not self._obs.valid:
            reward -= self.lost_penalty
        touched = False
        if self.result is None:
            contacts = sum(world.people_collisions().values())  # the target's among them
            touched, self._contacts = contacts > self._contacts, contacts
        return float(reward), touched

    @staticmethod
    def _array(obs: Observation) -> np.ndarray:
        x, y = (obs.x, obs.y) if obs.valid else (0.0, 0.0)
        return np.array([float(obs.valid), x, y, obs.v, obs.omega, *obs.odom], dtype=np.float64)

    def _close_run(self) -> None:
        if self._steps is not None:
            self._steps.close()  # closes the world
            self._steps = None


gymnasium.register(id=ENV_ID, entry_point="stereotrack.sim.gym_env:FollowEnv")
