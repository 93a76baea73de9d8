"""Dump Gymnasium's toy-text transition tables P for the grid-world presets of rlforge-mdp.

Run from the repository root with Gymnasium installed (tested with gymnasium 1.4.0):

    python tests/data/maps/gymnasium/gen_gymnasium_p.py

Writes one JSON file per environment next to this script. Each file holds
`P[s][a] = [[prob, next_state, reward, terminated], ...]` exactly as Gymnasium lists it
(`env.unwrapped.P`), the initial state distribution and the map layout. The Rust test
crates/rlforge-mdp/tests/grid_gymnasium.rs compares these tables with `grid::preset(..)`.
"""

import json
import os

import gymnasium as gym

HERE = os.path.dirname(os.path.abspath(__file__))

CASES = [
    ("frozenlake-4x4", "FrozenLake-v1", {"map_name": "4x4", "is_slippery": False}),
    ("frozenlake-4x4-slippery", "FrozenLake-v1", {"map_name": "4x4", "is_slippery": True}),
    ("frozenlake-8x8", "FrozenLake-v1", {"map_name": "8x8", "is_slippery": False}),
    ("frozenlake-8x8-slippery", "FrozenLake-v1", {"map_name": "8x8", "is_slippery": True}),
    ("cliffwalking", "CliffWalking-v1", {"is_slippery": False}),
    ("cliffwalking-slippery", "CliffWalking-v1", {"is_slippery": True}),
]


def main():
    for name, env_id, kwargs in CASES:
        env = gym.make(env_id, **kwargs).unwrapped
        n_s, n_a = env.observation_space.n, env.action_space.n
        table = [
            [
                [[float(p), int(s2), float(r), bool(t)] for (p, s2, r, t) in env.P[s][a]]
                for a in range(n_a)
            ]
            for s in range(n_s)
        ]
        if hasattr(env, "desc"):
            nrow, ncol = env.desc.shape
        else:
            nrow, ncol = env.shape
        out = {
            "preset": name,
            "env_id": env_id,
            "kwargs": kwargs,
            "gymnasium_version": gym.__version__,
            "nrow": int(nrow),
            "ncol": int(ncol),
            "n_states": int(n_s),
            "n_actions": int(n_a),
            "initial_state_distrib": [float(x) for x in env.initial_state_distrib],
            "P": table,
        }
        path = os.path.join(HERE, f"{name}.json")
        with open(path, "w") as f:
            json.dump(out, f, separators=(",", ":"))
            f.write("\n")
        print(path, os.path.getsize(path))


if __name__ == "__main__":
    main()
