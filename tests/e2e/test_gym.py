"""The Gymnasium environment: Gymnasium's own checker, the same episode for the same seed, and
the paper's controller as the agent's policy reproducing ``stereotrack run``'s trajectory."""

from __future__ import annotations

import csv
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from stereotrack.control.observation import PaperController
from stereotrack.sim.results import COLUMNS

ID = "stereotrack.sim.gym_env:stereotrack/Follow-v0"  # the README's line
PHYSICS = ("t", "robot_x", "robot_y", "robot_theta", "v", "omega", "v_ref", "omega_ref",
           "tau_r", "tau_l", "target_x", "target_y", "est_x", "est_y", "est_valid", "true_x",
           "true_y", "track_id")  # fmt: skip


def make(**kw):
    return gymnasium.make(ID, **kw)


def test_it_passes_gymnasiums_checker():
    env = make(scenario="paper_circle", perception="noisy", overrides=["duration=2.0"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # its advice on unbounded and unnormalised boxes
        check_env(env.unwrapped, skip_render_check=True)
    env.close()


def episode(env, seed, actions):
    obs, _ = env.reset(seed=seed)
    seen, rewards = [obs], []
    for a in actions:
        obs, r, term, trunc, _ = env.step(a)
        seen.append(obs)
        rewards.append(r)
        if term or trunc:
            break
    return np.array(seen), np.array(rewards), trunc


def test_the_same_seed_gives_the_same_episode():
    env = make(scenario="follow_circle", world="model", perception="noisy",
               overrides=["duration=3.0"])  # fmt: skip
    actions = np.random.default_rng(0).uniform(env.action_space.low, env.action_space.high,
                                               (200, 2))  # fmt: skip
    a = episode(env, 5, actions)
    b = episode(env, 5, actions)
    c = episode(env, 6, actions)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert a[2] and len(a[1]) == 90  # 3 s at 30 Hz: truncated at the duration
    assert not np.array_equal(a[0], c[0])
    # without a seed: the scenario's own first (seed 0 here), then new episodes
    env2 = make(scenario="follow_circle", world="model", perception="noisy",
                overrides=["duration=3.0"])  # fmt: skip
    first = episode(env2, None, actions)
    second = episode(env2, None, actions)
    assert np.array_equal(first[0], episode(env, 0, actions)[0])
    assert not np.array_equal(first[0], second[0])
    env.close()
    env2.close()


def read(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return np.array(rows[1:], dtype=float), rows[0]


@pytest.mark.parametrize(
    "scenario, args",
    [("paper_circle", ["--perception", "noisy"]),
     ("follow_circle", ["--world", "model", "--perception", "noisy"])],  # with the tracker
)  # fmt: skip
def test_the_papers_controller_as_the_policy_reproduces_run(cli, tmp_path, scenario, args):
    out = tmp_path / "run"
    assert cli("run", scenario, *args, "--duration", "6", "--seed", "3", "--no-plots",
               "--out", out) == 0  # fmt: skip
    want, header = read(out / "trajectory.csv")
    env = make(scenario=scenario, world=args[1] if args[0] == "--world" else None,
               perception="noisy", overrides=["duration=6.0"])  # fmt: skip
    _, info = env.reset(seed=3)
    policy = PaperController(env.unwrapped.config, None)
    while True:
        _, _, term, trunc, info = env.step(policy(info["observation"]))
        if term or trunc:
            break
    got = env.unwrapped.result.data
    assert got.shape == want.shape
    for name in PHYSICS:
        i, j = COLUMNS.index(name), header.index(name)
        np.testing.assert_allclose(got[:, i], want[:, j], rtol=1e-9, atol=1e-9, err_msg=name)


def test_the_readme_shows_the_id_as_a_literal_make_line():
    import re
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text(encoding="utf-8")
    assert re.search(r'gymnasium\.make\("([^"]+)"', readme).group(1) == ID
