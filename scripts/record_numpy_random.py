"""Records NumPy's own random streams for rlforge-core's NumPy-compatible generator tests.

Writes crates/rlforge-core/tests/data/numpy_random.json: for each seed, SeedSequence's
`generate_state(8)` words and PCG64's first raw 64-bit outputs, `Generator.random()` values and
`Generator.uniform(-0.05, 0.05, size=4)` (Gymnasium's CartPole reset draw; floats as their
IEEE bits), all from
`numpy.random.Generator(numpy.random.PCG64(numpy.random.SeedSequence(seed)))` as Gymnasium's
`seeding.np_random(seed)` builds it.

Usage: python scripts/record_numpy_random.py   (with numpy installed; .venv has it)
"""

from __future__ import annotations

import json
import pathlib

import numpy as np

SEEDS = [0, 1, 2, 3, 42, 123456789, 2**32 - 1, 2**32, 2**63, 2**64 - 1, 2**64, 2**100 + 7]
OUT = (pathlib.Path(__file__).resolve().parents[1] / "crates" / "rlforge-core" / "tests" / "data"
       / "numpy_random.json")


def record(seed: int) -> dict:
    state = np.random.SeedSequence(seed).generate_state(8, np.uint32)
    raw = np.random.PCG64(np.random.SeedSequence(seed)).random_raw(8)
    gen = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed)))
    randoms = gen.random(8)
    gen = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed)))
    uniform = gen.uniform(low=-0.05, high=0.05, size=(4,))
    return {
        "seed": str(seed),
        "generate_state_u32": [int(x) for x in state],
        "pcg64_raw": [str(int(x)) for x in raw],
        # float64 values as their IEEE bits (exact, and readable without hex-float parsing).
        "random_bits": [str(int(x)) for x in np.asarray(randoms, np.float64).view(np.uint64)],
        "uniform_cartpole_bits": [
            str(int(x)) for x in np.asarray(uniform, np.float64).view(np.uint64)
        ],
    }


def main() -> None:
    OUT.parent.mkdir(parents=True, exist_ok=True)
    data = {"numpy": np.__version__, "cases": [record(s) for s in SEEDS]}
    OUT.write_text(json.dumps(data, indent=1) + "\n")
    print(f"wrote {OUT} ({len(SEEDS)} seeds, numpy {np.__version__})")


if __name__ == "__main__":
    main()
