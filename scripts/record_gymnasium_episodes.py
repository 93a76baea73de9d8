#!/usr/bin/env python3
"""Records seeded Gymnasium 1.4 episodes that rlforge's envs must replay bit for bit.

Writes crates/rlforge-envs/tests/data/gymnasium_episodes.json, read by
crates/rlforge-envs/tests/gymnasium_episodes.rs, which builds each env with
`rlforge_envs::make(id)` and replays the episodes: the reset observation, then every
action (re-drawn from the rlforge action space where Gymnasium drew it from
`env.action_space`), observation, reward and flag must equal Gymnasium's bits.

What is recorded
----------------
* Every env id that rlforge registers and Gymnasium 1.4 has, built with
  ``gymnasium.make(id, **kwargs)`` (so its ``TimeLimit`` is present), for several seeds.
* A *case* is one env instance and a list of episodes: the first starts with
  ``reset(seed=s)``, later ones with ``reset()`` (the continuing stream) or another seed.
* Actions come from ``env.action_space`` seeded with ``action_space.seed(a)`` (``"space"``,
  the same space generator across the episodes of a case) or from a documented controller
  (``"scripted"``; e.g. CartPole's lean-following push, which reaches the 500-step
  truncation). An episode ends at termination or truncation, or after ``max_steps`` steps
  (CliffWalking has no time limit).
* One case is a space-sampling case per space kind (``"spaces"``): ``space.seed(s)`` then
  ``sample()`` several times, for Discrete (with a start), Box (bounded, half-bounded,
  unbounded, float32 and float64), MultiDiscrete and MultiBinary.

Number format: observations and continuous actions are float32 written as their IEEE bits
(``uint32``), rewards and float64 samples as their float64 bits (``uint64``), so the file is
exact. Flags are 0/1.

Usage: python scripts/record_gymnasium_episodes.py   (.venv has gymnasium 1.4 and numpy)
"""

from __future__ import annotations

import json
import pathlib

import gymnasium as gym
import numpy as np
from gymnasium import spaces

OUT = (pathlib.Path(__file__).resolve().parents[1] / "crates" / "rlforge-envs" / "tests"
       / "data" / "gymnasium_episodes.json")


def f32_bits(x) -> list[int]:
    return [int(v) for v in np.asarray(x, np.float32).reshape(-1).view(np.uint32)]


def f64_bits(x) -> int:
    return int(np.asarray(x, np.float64).reshape(()).view(np.uint64))


def obs_bits(obs) -> list[int]:
    """An observation in rlforge's buffer encoding (a Discrete value as one float32)."""
    return f32_bits(np.asarray(obs, np.float64).reshape(-1).astype(np.float32))


def cartpole_push(obs) -> int:
    """Push towards the pole's lean (angle plus angular velocity): balances for long."""
    return int(obs[2] + obs[3] > 0)


def mountain_car_pump(obs) -> int:
    """Push along the velocity (energy pumping): reaches the flag."""
    return 2 if obs[1] >= 0 else 0


def mountain_car_continuous_pump(obs) -> np.ndarray:
    return np.array([1.0 if obs[1] >= 0 else -1.0], np.float32)


def acrobot_pump(obs) -> int:
    """Torque along the first link's angular velocity: swings up."""
    return 2 if obs[4] >= 0 else 0


def pendulum_damp(obs) -> np.ndarray:
    """A bounded PD push towards upright; the episode truncates at 200 steps."""
    return np.array([np.clip(-2.0 * obs[1] - 0.5 * obs[2], -2.0, 2.0)], np.float32)


def cycle(actions):
    state = {"k": 0}

    def policy(_obs):
        a = actions[state["k"] % len(actions)]
        state["k"] += 1
        return a

    return policy


def taxi_greedy():
    """Greedy on Q* of plain Taxi (value iteration on Taxi-v4's own `P`): picks up and
    delivers the passenger, so fickle destinations change and episodes terminate."""
    P = gym.make("Taxi-v4").unwrapped.P
    q = np.zeros((500, 6))
    for _ in range(200):
        v = q.max(axis=1)
        q = np.array([[sum(p * (r + (0.0 if t else 0.99 * v[s2])) for p, s2, r, t in P[s][a])
                       for a in range(6)] for s in range(500)])

    def policy(obs):
        return int(np.argmax(q[int(obs)]))

    return policy


SCRIPTS = {
    "taxi_greedy": taxi_greedy(),
    "cartpole_push": cartpole_push,
    "mountain_car_pump": mountain_car_pump,
    "mountain_car_continuous_pump": mountain_car_continuous_pump,
    "acrobot_pump": acrobot_pump,
    "pendulum_damp": pendulum_damp,
    # FrozenLake: down, right, down, right, ... (slips decide where it goes).
    "frozen_lake_down_right": cycle([1, 2]),
    # CliffWalking: up, then right along row 2, then down: the safe path.
    "cliff_safe_path": cycle([0] + [1] * 11 + [2]),
    # Taxi: a fixed tour of moves, pickups and dropoffs.
    "taxi_tour": cycle([0, 0, 2, 2, 4, 1, 1, 3, 3, 5, 0, 2, 4, 5]),
}

# (env id, make kwargs, [cases]); a case is (actions, action seed, [(reset seed or None,
# max steps)], script name). Gymnasium 1.4 has no Taxi-v3; rlforge's Taxi-v3 equals
# Taxi-v4 without options, so it is replayed against Taxi-v4's episodes.
SPACE, SCRIPT = "space", "scripted"
ENVS = [
    ("CartPole-v1", {}, [
        (SPACE, 7, [(0, None), (None, None), (None, None)], None),
        (SPACE, 8, [(1, None), (2, None)], None),
        (SPACE, 9, [(123456789, None), (2**32 + 5, None)], None),
        (SCRIPT, None, [(3, None)], "cartpole_push"),  # truncated at 500
    ]),
    ("CartPole-v0", {}, [
        (SPACE, 1, [(5, None), (None, None)], None),
        (SCRIPT, None, [(6, None)], "cartpole_push"),  # truncated at 200
    ]),
    ("MountainCar-v0", {}, [
        (SPACE, 2, [(0, None), (None, 50)], None),  # truncated at 200
        (SCRIPT, None, [(11, None), (None, None)], "mountain_car_pump"),
    ]),
    ("MountainCarContinuous-v0", {}, [
        (SPACE, 3, [(0, 120), (None, 40)], None),
        (SCRIPT, None, [(12, None)], "mountain_car_continuous_pump"),
    ]),
    ("Acrobot-v1", {}, [
        (SPACE, 4, [(0, 150), (None, 40)], None),
        (SCRIPT, None, [(13, None)], "acrobot_pump"),
    ]),
    ("Pendulum-v1", {}, [
        (SPACE, 5, [(0, None), (None, 30)], None),  # truncated at 200
        (SCRIPT, None, [(14, 80)], "pendulum_damp"),
        (SPACE, 6, [(2**40, 20)], None),
    ]),
    ("FrozenLake-v1", {}, [
        (SPACE, 6, [(0, None), (None, None), (None, None), (None, None)], None),
        (SPACE, 7, [(1, None), (2, None), (None, None)], None),
        (SCRIPT, None, [(15, None), (None, None), (None, None)], "frozen_lake_down_right"),
    ]),
    ("FrozenLake-v1", {"is_slippery": False}, [
        (SPACE, 8, [(0, None), (None, None)], None),
    ]),
    ("FrozenLake8x8-v1", {}, [
        (SPACE, 9, [(0, None), (None, None), (3, None)], None),
    ]),
    ("CliffWalking-v1", {}, [
        (SPACE, 10, [(0, 150)], None),
        (SCRIPT, None, [(16, None), (None, None)], "cliff_safe_path"),
    ]),
    ("CliffWalkingSlippery-v1", {}, [
        (SPACE, 11, [(0, 150), (None, 60)], None),
        (SCRIPT, None, [(17, 100)], "cliff_safe_path"),
    ]),
    ("Taxi-v4", {}, [
        (SPACE, 12, [(0, None), (None, 40)], None),  # truncated at 200
        (SCRIPT, None, [(18, 60)], "taxi_tour"),
    ]),
    ("Taxi-v4", {"is_rainy": True, "fickle_passenger": True}, [
        (SPACE, 13, [(0, 120), (None, 60), (7, 60)], None),
        (SCRIPT, None, [(19, 80), (None, 80), (None, 80)], "taxi_tour"),
    ]),
    ("Taxi-v4", {}, [
        (SCRIPT, None, [(22, None), (None, None), (None, None)], "taxi_greedy"),
    ]),
    ("Taxi-v4", {"is_rainy": True, "fickle_passenger": True}, [
        (SCRIPT, None, [(23, None), (None, None), (None, None), (None, None)], "taxi_greedy"),
    ]),
    ("Taxi-v4", {"fickle_passenger": True, "fickle_probability": 1.0}, [
        (SCRIPT, None, [(24, None), (None, None), (None, None)], "taxi_greedy"),
        (SCRIPT, None, [(20, 60), (None, 60), (None, 60), (None, 60)], "taxi_tour"),
        (SPACE, 14, [(21, 200)], None),
    ]),
]


def action_record(space, a):
    if isinstance(space, spaces.Discrete):
        return int(a)
    return f32_bits(a)


def record_case(env_id, kwargs, case):
    actions, action_seed, episodes, script = case
    env = gym.make(env_id, **kwargs)
    if actions == SPACE:
        env.action_space.seed(action_seed)
    policy = SCRIPTS[script] if script else None
    out = []
    for seed, max_steps in episodes:
        obs, _ = env.reset(seed=seed)
        episode = {
            "seed": None if seed is None else str(seed),
            "max_steps": max_steps,
            "reset_obs": obs_bits(obs),
            "steps": [],
        }
        steps = episode["steps"]
        while max_steps is None or len(steps) < max_steps:
            a = env.action_space.sample() if policy is None else policy(obs)
            obs, reward, terminated, truncated, _ = env.step(a)
            steps.append({
                "action": action_record(env.action_space, a),
                "obs": obs_bits(obs),
                "reward": f64_bits(reward),
                "terminated": int(terminated),
                "truncated": int(truncated),
            })
            if terminated or truncated:
                break
        out.append(episode)
    env.close()
    return {
        "id": env_id,
        "kwargs": kwargs,
        "actions": actions,
        "action_seed": None if action_seed is None else str(action_seed),
        "script": script,
        "episodes": out,
    }


def space_cases():
    """`space.seed(s)` then `sample()` 6 times, for every space kind rlforge has."""
    inf = np.inf
    made = [
        ("Discrete(5)", spaces.Discrete(5)),
        ("Discrete(3, start=-2)", spaces.Discrete(3, start=-2)),
        ("Discrete(2**40)", spaces.Discrete(2**40)),
        ("Box(-1, 2, (3,), float32)", spaces.Box(-1.0, 2.0, (3,), np.float32)),
        ("Box(-1, 2, (2, 2), float64)", spaces.Box(-1.0, 2.0, (2, 2), np.float64)),
        ("Box(mixed, float32)", spaces.Box(
            np.array([-inf, 0.5, -inf, -3.0, 2.0, -inf], np.float32),
            np.array([inf, inf, 4.0, 3.0, inf, inf], np.float32), dtype=np.float32)),
        ("Box(unbounded, (4,), float32)", spaces.Box(-inf, inf, (4,), np.float32)),
        ("Box(mixed, float64)", spaces.Box(
            np.array([1.0, -inf, -inf]), np.array([inf, 0.0, inf]), dtype=np.float64)),
        ("MultiDiscrete([3, 5, 2])", spaces.MultiDiscrete([3, 5, 2])),
        ("MultiDiscrete([4, 7], start=[-1, 3])", spaces.MultiDiscrete([4, 7], start=[-1, 3])),
        ("MultiBinary(5)", spaces.MultiBinary(5)),
        ("MultiBinary(9)", spaces.MultiBinary(9)),
    ]
    out = []
    for name, space in made:
        for seed in (0, 1, 42, 2**33 + 1):
            space.seed(seed)
            samples = []
            for _ in range(6):
                x = space.sample()
                if isinstance(space, spaces.Box):
                    samples.append(f32_bits(x) if space.dtype == np.float32
                                   else [str(f64_bits(v)) for v in np.asarray(x).reshape(-1)])
                else:
                    samples.append([int(v) for v in np.asarray(x).reshape(-1)])
            out.append({"space": name, "seed": str(seed), "samples": samples})
    return out


def main() -> None:
    cases = [record_case(env_id, kwargs, case)
             for env_id, kwargs, cs in ENVS for case in cs]
    data = {
        "gymnasium": gym.__version__,
        "numpy": np.__version__,
        "cases": cases,
        "spaces": space_cases(),
    }
    OUT.parent.mkdir(parents=True, exist_ok=True)
    # One case per line keeps diffs readable and the file compact.
    lines = ",\n".join(json.dumps(c, separators=(",", ":")) for c in cases)
    space_lines = ",\n".join(json.dumps(c, separators=(",", ":")) for c in data["spaces"])
    OUT.write_text(
        "{" + f'"gymnasium":{json.dumps(gym.__version__)},"numpy":{json.dumps(np.__version__)},\n'
        + '"cases":[\n' + lines + '\n],\n"spaces":[\n' + space_lines + "\n]}\n")
    n = sum(len(e["steps"]) for c in cases for e in c["episodes"])
    truncated = sum(e["steps"][-1]["truncated"] for c in cases for e in c["episodes"]
                    if e["steps"])
    print(f"wrote {OUT}: {len(cases)} cases, {n} steps, {truncated} truncated episodes "
          f"(gymnasium {gym.__version__}, numpy {np.__version__})")


if __name__ == "__main__":
    main()
