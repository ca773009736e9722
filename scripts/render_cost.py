"""Render cost of the stereo pair at the camera's resolution (320×240 by default) in two
scenes, measured the same way (process CPU time and wall time per ``render_stereo`` call,
after a warm-up, the robot following the target with the scenario's own controller):

(a) today's follow_circle: the round proxy on the open floor, no room;
(b) the same scenario with the humanoid target, three distractors (one of them the target's
    look-alike) and a furnished room.

With ``--loop SECONDS`` it also runs the closed loop (``stereotrack.sim.runner.run``: stereo
perception with the oracle detector in both scenes, since the colour detector cannot find a
dressed person) for that long in each scene and reports the real-time factor (simulated time
over wall time) and the render time per pair inside the loop.

Usage: ``.venv/bin/python scripts/render_cost.py [--frames N] [--loop S] [--seed S]
[--save DIR]``. Timings on a shared machine are noisy; process CPU time is the steadier
figure.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import cv2
import numpy as np
import pybullet as p

from stereotrack.sim.config import load_scenario
from stereotrack.sim.runner import build, generators, make_perception, make_target, run
from stereotrack.sim.worlds.camera import RightCameraError
from stereotrack.sim.worlds.clothing import ClothingParams
from stereotrack.sim.worlds.people import Person, PersonParams
from stereotrack.sim.worlds.pybullet import PyBulletWorld
from stereotrack.sim.worlds.room import RoomParams
from stereotrack.sim.worlds.targets import CirclePath, PolylinePath


def busy_scene_kwargs(seed: int) -> dict:
    """Scene (b)'s extra world arguments: humanoid target, three distractors, a room."""
    distractors = [
        # crosses the target's circle back and forth
        Person(PolylinePath([(-2.5, 3.5), (4.5, -1.5)], speed=1.1, loop=True)),
        # the target's look-alike on a smaller, opposite circle
        Person(CirclePath((1.0, 1.0), 1.8, -0.45, 1.0), PersonParams(same_clothes_as=0)),
        # walks, stops, walks on
        Person(PolylinePath([(3.5, 3.8), (-1.5, 3.8), (-1.5, -1.8)], 0.9, [2.0, 3.0, 1.0], True)),
    ]
    return {
        "humanoid": PersonParams(height=1.7, clothing=ClothingParams()),
        "people": distractors,
        "room": RoomParams(layout="room"),
        "rng": np.random.default_rng(seed),
    }


def measure(scene: str, frames: int, seed: int, save: Path | None) -> dict:
    cfg = load_scenario("follow_circle", [f"seed={seed}"])
    world = PyBulletWorld(
        cfg.robot.params(), make_target(cfg), (cfg.start.x, cfg.start.y, cfg.start.theta),
        cfg.rates.physics, cfg.scene, cfg.camera,
        RightCameraError(**cfg.noise.right_camera_error()),
        **(busy_scene_kwargs(seed) if scene == "b" else {}),
    )  # fmt: skip
    substeps = cfg.rates.substeps * cfg.rates.perception_every
    world.render_stereo()  # warm-up: renderer selection, texture upload
    cpu = wall = 0.0
    for k in range(frames):
        world.step(substeps)
        # the robot stays 1 m behind the target on the circle (kinematic: this measures the
        # renderer on the scene the follower sees, not the controller)
        x, y = world.target_position()
        th = world.target.heading(world.time)
        p.resetBasePositionAndOrientation(
            world.body, [x - math.cos(th), y - math.sin(th), world.robot.wheel_radius],
            p.getQuaternionFromEuler([0, 0, th]), physicsClientId=world.client,
        )  # fmt: skip
        c0, w0 = time.process_time(), time.perf_counter()
        frame = world.render_stereo()
        cpu += time.process_time() - c0
        wall += time.perf_counter() - w0
        if save is not None and k % max(1, frames // 4) == 0:
            save.mkdir(parents=True, exist_ok=True)
            img = np.hstack([frame.left, frame.right])
            cv2.imwrite(str(save / f"{scene}_{k:03d}.png"), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
    out = {"scene": scene, "frames": frames, "cpu_ms": 1e3 * cpu / frames,
           "wall_ms": 1e3 * wall / frames}  # fmt: skip
    if scene == "b":
        out["room_triangles"] = world._room.triangles
        out["person_triangles"] = [b.triangles for b in world._bodies if b is not None]
    world.close()
    return out


def loop(scene: str, seconds: float, seed: int) -> dict:
    """The closed loop in ``scene`` for ``seconds``: real-time factor and render time."""
    cfg = load_scenario(
        "follow_circle", [f"seed={seed}", f"duration={seconds}", "stereo.detector=oracle"]
    )
    parts = build(cfg)
    if scene == "b":
        old = parts.world
        parts.world = PyBulletWorld(
            old.robot, old.target, (cfg.start.x, cfg.start.y, cfg.start.theta),
            cfg.rates.physics, cfg.scene, cfg.camera, old.right_error,
            **busy_scene_kwargs(seed),
        )  # fmt: skip
        old.close()
        parts.perception = make_perception(cfg, generators(cfg.seed)[0], parts.world, None)
    world = parts.world
    c0, w0 = time.process_time(), time.perf_counter()
    result = run(cfg, parts=parts)
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    out = {
        "scene": scene, "sim_s": seconds, "wall_s": wall, "cpu_s": cpu,
        "rtf_wall": seconds / wall, "rtf_cpu": seconds / cpu,
        "render_ms_per_pair": 1e3 * world.render_seconds / max(1, world.render_calls),
        "render_share": world.render_seconds / wall,
        "rms_distance_error": result.summary.get("rms_distance_error"),
        "perception": result.summary.get("perception"),
    }  # fmt: skip
    if scene == "b":
        out["people_collisions"] = world.people_collisions()
        out["furniture_collisions"] = world.furniture_collisions()
    world.close()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--loop", type=float, default=0.0, help="closed-loop seconds per scene")
    ap.add_argument("--save", type=Path, default=None, help="write a few stereo pairs here")
    args = ap.parse_args()
    a = measure("a", args.frames, args.seed, args.save)
    b = measure("b", args.frames, args.seed, args.save)
    print(json.dumps([a, b], indent=1))
    print(f"(b)/(a): cpu {b['cpu_ms'] / a['cpu_ms']:.2f}x, wall {b['wall_ms'] / a['wall_ms']:.2f}x")
    if args.loop > 0:
        print(json.dumps([loop("a", args.loop, args.seed), loop("b", args.loop, args.seed)],
                         indent=1))  # fmt: skip


if __name__ == "__main__":
    main()
