#!/usr/bin/env python3
"""Export Gymnasium's toy-text transition tables `env.unwrapped.P` to JSON.

The files land in tests/data/mdp/ and are read by `rlforge_mdp::import::read_gymnasium`
and checked by crates/rlforge-mdp/tests/formats.rs.

Each file is one JSON object:

    {
      "env_id": "FrozenLake-v1",
      "kwargs": {"map_name": "4x4", "is_slippery": true},
      "gymnasium_version": "1.4.0",
      "action_names": ["left", "down", "right", "up"],
      "initial_state_distrib": [1.0, 0.0, ...],
      "P": {"0": {"0": [[prob, next_state, reward, terminated], ...], ...}, ...}
    }

`P` is exactly what `json.dump(env.unwrapped.P)` writes (keys become strings, tuples become
lists); numpy scalars are turned into Python numbers first because `json` cannot write them.
Floats are written with `repr`, so every probability and reward round-trips bit for bit.

Usage (from the repository root, with gymnasium installed in a venv outside the repo):

    python3 -m venv /tmp/venv && /tmp/venv/bin/pip install gymnasium numpy
    /tmp/venv/bin/python scripts/export_gymnasium_toytext.py [--out tests/data/mdp]
"""

import argparse
import json
import os
import tempfile

import gymnasium as gym
import numpy as np

# (file stem, env id, make kwargs, action names in Gymnasium's action order)
EXPORTS = [
    ("frozenlake4x4", "FrozenLake-v1", {"map_name": "4x4", "is_slippery": True},
     ["left", "down", "right", "up"]),
    ("frozenlake4x4_deterministic", "FrozenLake-v1", {"map_name": "4x4", "is_slippery": False},
     ["left", "down", "right", "up"]),
    ("frozenlake8x8", "FrozenLake-v1", {"map_name": "8x8", "is_slippery": True},
     ["left", "down", "right", "up"]),
    ("cliffwalking", "CliffWalking-v1", {},
     ["up", "right", "down", "left"]),
    ("cliffwalking_slippery", "CliffWalkingSlippery-v1", {},
     ["up", "right", "down", "left"]),
    ("taxi", "Taxi-v4", {},
     ["south", "north", "east", "west", "pickup", "dropoff"]),
]


def plain(x):
    """Python scalars for json: numpy ints/floats/bools become int/float/bool."""
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x)
    raise TypeError(f"unexpected value {x!r} of type {type(x)}")


def table(P):
    """P[s][a] = [(p, s', r, terminated), ...] with string keys, as json.dump writes it."""
    out = {}
    for s, acts in P.items():
        out[str(int(s))] = {
            str(int(a)): [[plain(p), plain(s2), plain(r), plain(t)] for (p, s2, r, t) in trans]
            for a, trans in acts.items()
        }
    return out


def export(out_dir, stem, env_id, kwargs, action_names):
    env = gym.make(env_id, **kwargs)
    u = env.unwrapped
    assert u.action_space.n == len(action_names), (env_id, u.action_space.n)
    doc = {
        "env_id": env_id,
        "kwargs": kwargs,
        "gymnasium_version": gym.__version__,
        "action_names": action_names,
        "initial_state_distrib": [float(x) for x in u.initial_state_distrib],
        "P": table(u.P),
    }
    path = os.path.join(out_dir, stem + ".json")
    # Atomic write: temp file in the same directory, fsync, rename.
    fd, tmp = tempfile.mkstemp(dir=out_dir, prefix="." + stem, suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        json.dump(doc, f, separators=(",", ":"))
        f.write("\n")
        f.flush()
        os.fsync(f.fileno())
    os.chmod(tmp, 0o644)  # mkstemp makes 0600 files
    os.replace(tmp, path)
    n_entries = sum(len(t) for acts in u.P.values() for t in acts.values())
    print(f"{path}: {len(u.P)} states, {u.action_space.n} actions, {n_entries} entries")


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=os.path.join(here, "..", "tests", "data", "mdp"))
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    for stem, env_id, kwargs, names in EXPORTS:
        export(args.out, stem, env_id, kwargs, names)


if __name__ == "__main__":
    main()
