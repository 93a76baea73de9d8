"""Dump Gymnasium's ansi frames of the toy-text envs for rlforge-envs' render tests.

Run from the repository root with gymnasium 1.4 installed:

    python scripts/gen_toy_text_ansi.py

Writes tests/data/gymnasium/toy_text_ansi.json: for each env, a few (state, last action)
pairs and `env.render()` in render_mode="ansi" after setting `env.unwrapped.s` and
`env.unwrapped.lastaction` (crates/rlforge-envs/tests/toy_text.rs compares them).
"""

import json
import os

import gymnasium as gym

OUT = os.path.join("tests", "data", "gymnasium", "toy_text_ansi.json")

CASES = [
    ("FrozenLake-v1", {}, [(0, None), (5, 1), (14, 2), (15, 3)]),
    ("FrozenLake8x8-v1", {}, [(0, None), (27, 0), (63, 2)]),
    ("CliffWalking-v1", {}, [(36, None), (13, 1), (47, 2)]),
    ("Taxi-v4", {}, [(0, None), (17, 4), (328, 0), (479, 5), (97, 3)]),
]


def main():
    out = []
    for env_id, kwargs, states in CASES:
        env = gym.make(env_id, render_mode="ansi", **kwargs)
        env.reset(seed=0)
        frames = []
        for s, a in states:
            env.unwrapped.s = s
            env.unwrapped.lastaction = a
            frames.append({"state": s, "last_action": a, "text": env.render()})
        out.append({"env_id": env_id, "kwargs": kwargs, "frames": frames})
    with open(OUT, "w") as f:
        json.dump({"gymnasium_version": gym.__version__, "envs": out}, f, indent=1)
        f.write("\n")
    print(OUT, os.path.getsize(OUT))


if __name__ == "__main__":
    main()
