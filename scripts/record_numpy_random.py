"""Records NumPy's own random streams for rlforge-core's NumPy-compatible generator tests.

Writes crates/rlforge-core/tests/data/numpy_random.json: for each seed, SeedSequence's
`generate_state(8)` words and PCG64's first raw 64-bit outputs, `Generator.random()` values and
`Generator.uniform(-0.05, 0.05, size=4)` (Gymnasium's CartPole reset draw; floats as their
IEEE bits), `integers` on its 32-bit and 64-bit paths and interleaved with `random`, `integers` with
`dtype=int8` (MultiBinary's draw, on bytes of 32-bit outputs), `random(dtype=float32)`,
`standard_normal` and `standard_exponential` (the ziggurats: the first draws as bits, and an
FNV-1a hash of the bits of many draws, so that every layer and the rare tail and rejection
branches are exercised), all from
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


ZIGGURAT_DRAWS = 200_000


def fnv1a(values: np.ndarray) -> str:
    """FNV-1a (64-bit) over the little-endian bytes of `values`' IEEE bits."""
    h = 0xCBF29CE484222325
    for b in np.asarray(values, np.float64).view(np.uint64).astype("<u8").tobytes():
        h = ((h ^ b) * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return str(h)


def bits(values) -> list[str]:
    return [str(int(x)) for x in np.asarray(values, np.float64).view(np.uint64)]


def record(seed: int) -> dict:
    state = np.random.SeedSequence(seed).generate_state(8, np.uint32)
    raw = np.random.PCG64(np.random.SeedSequence(seed)).random_raw(8)
    gen = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed)))
    randoms = gen.random(8)
    gen = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed)))
    uniform = gen.uniform(low=-0.05, high=0.05, size=(4,))
    gen = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed)))
    small = gen.integers(0, 2, size=9)  # 32-bit path, buffered halves
    wide = gen.integers(-(10**12), 10**12, size=4)  # 64-bit Lemire path
    # Interleaved draws: random() leaves the 32-bit half buffered by integers() in place.
    gen = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed)))
    mixed = []
    for k in range(6):
        if k % 2:
            mixed.append(["random", str(int(np.float64(gen.random()).view(np.uint64)))])
        else:
            mixed.append(["integers", str(int(gen.integers(3, 17)))])
    gen = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed)))
    int8 = gen.integers(0, 2, size=11, dtype=np.int8)
    int8_then = gen.integers(0, 2, size=3, dtype=np.int8)  # a fresh byte buffer per call
    after_int8 = gen.random()
    gen = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed)))
    f32 = gen.random(5, dtype=np.float32)
    gen = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed)))
    normal = gen.standard_normal(8)
    gen = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed)))
    expo = gen.standard_exponential(8)
    return {
        "seed": str(seed),
        "integers_int8_0_2": [int(x) for x in int8] + [int(x) for x in int8_then],
        "random_after_int8_bits": bits([after_int8])[0],
        "random_f32_bits": [int(x) for x in np.asarray(f32, np.float32).view(np.uint32)],
        "standard_normal_bits": bits(normal),
        "standard_exponential_bits": bits(expo),
        "integers_0_2": [int(x) for x in small],
        "integers_wide": [str(int(x)) for x in wide],
        "mixed": mixed,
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
    # Many draws from two seeds, hashed: normal and exponential each, and interleaved.
    data["ziggurat"] = []
    for seed in (0, 12345):
        gen = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed)))
        normal = gen.standard_normal(ZIGGURAT_DRAWS)
        expo = gen.standard_exponential(ZIGGURAT_DRAWS)
        data["ziggurat"].append({
            "seed": str(seed),
            "draws": ZIGGURAT_DRAWS,
            "normal_then_exponential_fnv1a": fnv1a(np.concatenate([normal, expo])),
            "normal_max_bits": bits([np.abs(normal).max()])[0],
        })
    OUT.write_text(json.dumps(data, indent=1) + "\n")
    print(f"wrote {OUT} ({len(SEEDS)} seeds, numpy {np.__version__})")


if __name__ == "__main__":
    main()
