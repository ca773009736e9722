"""Per-frame cost of the people pipeline against today's StereoPipeline, on the same frames.

    .venv/bin/python tests/perception/bench_people.py [--frames 40]

Frames: (1) the PyBullet world's orange proxy walking 2 → 5 m away (today's pipeline's own
case: colour detection, band matching), (2) the world's walking humanoid on the same path,
(3) three DeepMimic humanoids in a furnished room (people_scenes.py). Today's colour detector
finds no person by colour in (2) and (3) (at most a skin-coloured blob); its depth detector is
timed as today's colour-free option. Rendering is not timed. Wall-clock figures on a shared
machine are noisy: compare them run against run, not with figures from elsewhere.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))

from people_scenes import Furniture, Person, Scene

from stereotrack.control.robot import RobotParams
from stereotrack.perception.people.pipeline import (
    PeoplePipeline,
    PeoplePipelineParams,
)
from stereotrack.perception.stereo.pipeline import PipelineConfig, StereoPipeline
from stereotrack.sim.worlds.people import PersonParams
from stereotrack.sim.worlds.pybullet import PyBulletWorld
from stereotrack.sim.worlds.targets import PolylinePath


def world_frames(n: int, humanoid: bool):
    """The PyBullet world's target walking away from 2 to 5 m: the orange proxy, or the
    walking humanoid (sim/worlds/humanoid.py)."""
    world = PyBulletWorld(
        RobotParams(), PolylinePath([(2.0, 0.3), (5.0, -0.5)], speed=1.0, loop=False),
        (0, 0, 0), 240.0, humanoid=PersonParams(height=1.7) if humanoid else None,
        rng=np.random.default_rng(1),
    )  # fmt: skip
    frames = []
    for _ in range(n):
        world.step(8)
        frames.append(world.render_stereo())
    rig = world.rig
    world.close()
    return frames, rig.K, rig.baseline, rig.mount_pose_robot(0.0)


def room_frames(n: int):
    frames = []
    rng = np.random.default_rng(5)
    for k in range(n):
        phase = 0.3 * k
        with Scene(rng) as sc:
            sc.add_person(Person(2.5 + 0.05 * k, 0.4, math.pi, phase=phase))
            sc.add_person(Person(3.5, -0.7, math.pi / 2, phase=phase + 1.0))
            sc.add_person(Person(5.0, 0.6, 0.3, phase=phase + 2.0, height=1.6))
            sc.add_furniture(Furniture("table", 3.0, 1.4))
            sc.add_furniture(Furniture("chair", 2.2, -1.1, yaw=0.5))
            sc.add_furniture(
                Furniture("wall", 6.5, 0.0, yaw=math.pi / 2, surface="plaster", size=(8, 0.1, 2.6))
            )
            frame, _ = sc.render()
            frames.append(frame)
            K, baseline, T = sc.K, sc.rig.baseline, sc.T_robot_cam
    return frames, K, baseline, T


def timed(process, frames) -> tuple[float, object]:
    process(frames[0])  # warm-up (imports, matcher set-up)
    t0 = time.perf_counter()
    out = None
    for frame in frames:
        out = process(frame)
    return (time.perf_counter() - t0) / len(frames) * 1e3, out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=40)
    n = ap.parse_args().frames
    for name, (frames, K, baseline, T) in (
        ("world: orange proxy walking 2-5 m", world_frames(n, humanoid=False)),
        ("world: walking humanoid 2-5 m", world_frames(n, humanoid=True)),
        ("3 DeepMimic humanoids in a room", room_frames(max(n // 4, 5))),
    ):
        today = StereoPipeline(K, baseline, T)
        depth = StereoPipeline(K, baseline, T, PipelineConfig(detector="depth"))
        people = PeoplePipeline(K, baseline, T)
        tracked = PeoplePipeline(K, baseline, T, PeoplePipelineParams(coarse_every=5))

        def track(frame, pipe=tracked, state={"pred": None}):  # noqa: B006 - per-run state
            ests = pipe.process(frame.left, frame.right, predictions=state["pred"])
            state["pred"] = [(e.x, e.y) for e in ests] or None
            return ests

        rows = [
            ("today: StereoPipeline (colour, band)", lambda f, p=today: p.process(f.left, f.right)),
            (
                "today: StereoPipeline (depth detector)",
                lambda f, p=depth: p.process(f.left, f.right),
            ),
            ("people: coarse + fine every frame", lambda f, p=people: p.process(f.left, f.right)),
            ("people: tracked, coarse every 5th frame", track),
        ]
        print(f"{name} ({len(frames)} frames, 320x240)")
        for label, fn in rows:
            ms, out = timed(fn, frames)
            found = (
                (len(out) if isinstance(out, list) else int(out.valid)) if out is not None else 0
            )
            print(f"  {label:42s} {ms:7.1f} ms/frame   (last frame: {found} found)")


if __name__ == "__main__":
    main()
