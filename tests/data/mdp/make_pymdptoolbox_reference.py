#!/usr/bin/env python3
"""Reference data from pymdptoolbox and numpy for crates/rlforge-mdp/tests/formats.rs.

Writes, next to this script:
  forest_P.npy, forest_R.npy        mdptoolbox.example.forest() (P (2,3,3), R (3,2))
  rand_P.npy                        a random 5-state, 3-action P (A,S,S) with zeros
  rand_R3.npy, rand_R2.npy, rand_R1.npy   rewards (A,S,S), (S,A), (S,) for it
  rand_R2_f32.npy                   rand_R2 as float32
  rand_pymdptoolbox.json            rand_P and rand_R3 as nested JSON arrays
  npy/*.npy                         files the strict .npy reader must accept or refuse
  pymdptoolbox_reference.json       per case: pymdptoolbox's expected rewards R[a][s]
                                    (its `_computeReward`), PolicyIteration's V and policy
  gymnasium_values.json             V* of the Gymnasium exports (frozenlake4x4,
                                    cliffwalking) from pymdptoolbox PolicyIteration

Usage: python3 -m venv /tmp/v && /tmp/v/bin/pip install pymdptoolbox numpy
       /tmp/v/bin/python tests/data/mdp/make_pymdptoolbox_reference.py
"""

import json
import os

import numpy as np
import mdptoolbox.example
import mdptoolbox.mdp

HERE = os.path.dirname(os.path.abspath(__file__))
GAMMA = 0.9


def save(name, arr):
    np.save(os.path.join(HERE, name), arr)


def solve(P, R, gamma):
    pi = mdptoolbox.mdp.PolicyIteration(P, R, gamma, eval_type=0)  # exact (matrix) evaluation
    pi.run()
    return {
        "gamma": gamma,
        "R_expected": [np.asarray(r).reshape(-1).tolist() for r in pi.R],  # R[a][s]
        "V": [float(v) for v in pi.V],
        "policy": [int(a) for a in pi.policy],
    }


def main():
    ref = {}
    P, R = mdptoolbox.example.forest()
    save("forest_P.npy", P)
    save("forest_R.npy", R)
    ref["forest"] = solve(P, R, GAMMA)

    rng = np.random.default_rng(7)
    A, S = 3, 5
    W = rng.random((A, S, S)) * (rng.random((A, S, S)) < 0.6)
    W[:, :, 0] += 0.05  # every row has mass
    P = W / W.sum(axis=2, keepdims=True)
    R3 = np.round(rng.normal(size=(A, S, S)), 3)
    R2 = np.round(rng.normal(size=(S, A)), 3)
    R1 = np.round(rng.normal(size=(S,)), 3)
    save("rand_P.npy", P)
    save("rand_R3.npy", R3)
    save("rand_R2.npy", R2)
    save("rand_R1.npy", R1)
    save("rand_R2_f32.npy", R2.astype("<f4"))
    ref["rand_R3"] = solve(P, R3, GAMMA)
    ref["rand_R2"] = solve(P, R2, GAMMA)
    ref["rand_R1"] = solve(P, R1, GAMMA)
    ref["rand_R2_f32"] = solve(P, R2.astype("<f4").astype("<f8"), GAMMA)
    with open(os.path.join(HERE, "rand_pymdptoolbox.json"), "w") as f:
        json.dump({"transitions": P.tolist(), "reward": R3.tolist(), "discount": GAMMA}, f)
        f.write("\n")

    os.makedirs(os.path.join(HERE, "npy"), exist_ok=True)
    m = np.arange(6, dtype="<f8").reshape(2, 3) / 7.0
    np.save(os.path.join(HERE, "npy", "f8_2x3.npy"), m)
    np.save(os.path.join(HERE, "npy", "f4_2x3.npy"), m.astype("<f4"))
    np.save(os.path.join(HERE, "npy", "scalar.npy"), np.float64(2.5))
    np.save(os.path.join(HERE, "npy", "i8_2x3.npy"), np.arange(6, dtype="<i8").reshape(2, 3))
    np.save(os.path.join(HERE, "npy", "be_f8_2x3.npy"), m.astype(">f8"))
    np.save(os.path.join(HERE, "npy", "fortran_2x3.npy"), np.asfortranarray(m))
    with open(os.path.join(HERE, "npy", "v2_f8_2x3.npy"), "wb") as f:
        np.lib.format.write_array(f, m, version=(2, 0))

    with open(os.path.join(HERE, "pymdptoolbox_reference.json"), "w") as f:
        json.dump(ref, f, indent=1)
        f.write("\n")

    # V* of the Gymnasium exports. A state entered only by terminated entries is absorbing
    # with reward 0 (the episode has ended there); these two tables need no state splitting.
    vals = {}
    for stem in ["frozenlake4x4", "cliffwalking"]:
        with open(os.path.join(HERE, stem + ".json")) as f:
            doc = json.load(f)
        table = doc["P"]
        S = len(table)
        A = len(table["0"])
        ends = set()
        goes_on = set()
        for s in table:
            for a in table[s]:
                for p, s2, r, t in table[s][a]:
                    (ends if t else goes_on).add(s2)
        assert not (ends & goes_on), stem
        P = np.zeros((A, S, S))
        R = np.zeros((A, S, S))
        for s in range(S):
            for a in range(A):
                if s in ends:
                    P[a, s, s] = 1.0
                    continue
                for p, s2, r, t in table[str(s)][str(a)]:
                    # Duplicate successors add up; their rewards are equal in these tables.
                    P[a, s, s2] += p
                    R[a, s, s2] = r
        g = 0.95
        vals[stem] = {"gamma": g, "V": solve(P, R, g)["V"], "terminal": sorted(ends)}
    with open(os.path.join(HERE, "gymnasium_values.json"), "w") as f:
        json.dump(vals, f, indent=1)
        f.write("\n")


if __name__ == "__main__":
    main()
