"""Records NumPy's ziggurat tables for rlforge-core's `Generator.normal`/`exponential`.

NumPy's `random_standard_normal` and `random_standard_exponential` (ziggurat methods of
Marsaglia & Tsang, 2000, with 256 layers) read six tables: `ki/wi/fi_double` (normal) and
`ke/we/fe_double` (exponential). Recomputing them from their definition in float64 does
not give NumPy's bits (its tables were made in higher precision), so this script reads them
out of the installed NumPy's compiled `numpy.random._generator` module: each table is the
256-element array in the binary whose entries agree, to 1e-9 relative, with the float64
recomputation below (the match must be unique). It writes them, as exact bit patterns, to
crates/rlforge-core/src/numpy_random/ziggurat.rs.

The draws made with the tables are checked against NumPy itself by
crates/rlforge-core/tests/numpy_random.rs (values from scripts/record_numpy_random.py).

Usage: python scripts/record_numpy_ziggurat.py   (with numpy installed; .venv has it)
"""

from __future__ import annotations

import math
import pathlib
import struct

import numpy as np
import numpy.random._generator as npgen

OUT = (pathlib.Path(__file__).resolve().parents[1] / "crates" / "rlforge-core" / "src"
       / "numpy_random" / "ziggurat.rs")

# The tail cut-offs and layer areas of the 256-layer normal and exponential ziggurats
# (Marsaglia & Tsang 2000); NumPy's `ziggurat_nor_r` and `ziggurat_exp_r`.
NOR_R = 3.6541528853610087963519472518
NOR_V = 0.00492867323397465524494
EXP_R = 7.6971174701310497140446280481
EXP_V = 0.0039496598225815571993


def approx_normal():
    """The normal tables recomputed in float64 (close to NumPy's, not equal)."""
    m1 = 2.0**52
    ki, wi, fi = [0.0] * 256, [0.0] * 256, [0.0] * 256
    dn = tn = NOR_R
    q = NOR_V / math.exp(-0.5 * dn * dn)
    ki[0], ki[1] = (dn / q) * m1, 0.0
    wi[0], wi[255] = q / m1, dn / m1
    fi[0], fi[255] = 1.0, math.exp(-0.5 * dn * dn)
    for i in range(254, 0, -1):
        dn = math.sqrt(-2.0 * math.log(NOR_V / dn + math.exp(-0.5 * dn * dn)))
        ki[i + 1] = (dn / tn) * m1
        tn = dn
        fi[i] = math.exp(-0.5 * dn * dn)
        wi[i] = dn / m1
    return ki, wi, fi


def approx_exponential():
    """The exponential tables recomputed in float64 (close to NumPy's, not equal)."""
    m2 = 2.0**53
    ke, we, fe = [0.0] * 256, [0.0] * 256, [0.0] * 256
    de = te = EXP_R
    q = EXP_V / math.exp(-de)
    ke[0], ke[1] = (de / q) * m2, 0.0
    we[0], we[255] = q / m2, de / m2
    fe[0], fe[255] = 1.0, math.exp(-de)
    for i in range(254, 0, -1):
        de = -math.log(EXP_V / de + math.exp(-de))
        ke[i + 1] = (de / te) * m2
        te = de
        fe[i] = math.exp(-de)
        we[i] = de / m2
    return ke, we, fe


def close(a: float, b: float) -> bool:
    return a == b or abs(a - b) <= 1e-9 * max(abs(a), abs(b))


def find(blob: bytes, approx: list[float], fmt: str) -> list:
    """The unique 256-entry array of `fmt` ('d' or 'Q') in `blob` matching `approx`."""
    size = 8 * 256
    hits = []
    first = approx[0]
    for off in range(0, len(blob) - size + 1, 8):
        (x,) = struct.unpack_from("<" + fmt, blob, off)
        if not close(float(x), first):
            continue
        vals = struct.unpack_from("<256" + fmt, blob, off)
        if all(close(float(v), a) for v, a in zip(vals, approx)):
            hits.append(vals)
    if len(hits) != 1 or len(set(hits)) != 1:
        raise SystemExit(f"expected one table near {first!r}, found {len(hits)}")
    return list(hits[0])


def rust_u64(name: str, vals: list[int]) -> str:
    body = "".join(f"    0x{v:016X},\n" for v in vals)
    return f"pub(super) const {name}: [u64; 256] = [\n{body}];\n"


def rust_f64(name: str, vals: list[float]) -> str:
    bits = [struct.unpack("<Q", struct.pack("<d", v))[0] for v in vals]
    body = "".join(f"    f64::from_bits(0x{b:016X}), // {v!r}\n" for b, v in zip(bits, vals))
    return f"pub(super) const {name}: [f64; 256] = [\n{body}];\n"


def main() -> None:
    blob = pathlib.Path(npgen.__file__).read_bytes()
    ki, wi, fi = approx_normal()
    ke, we, fe = approx_exponential()
    tables = [
        ("KI_DOUBLE", find(blob, ki, "Q"), rust_u64),
        ("WI_DOUBLE", find(blob, wi, "d"), rust_f64),
        ("FI_DOUBLE", find(blob, fi, "d"), rust_f64),
        ("KE_DOUBLE", find(blob, ke, "Q"), rust_u64),
        ("WE_DOUBLE", find(blob, we, "d"), rust_f64),
        ("FE_DOUBLE", find(blob, fe, "d"), rust_f64),
    ]
    text = (
        "//! NumPy's ziggurat tables for `standard_normal` (`KI/WI/FI`) and\n"
        "//! `standard_exponential` (`KE/WE/FE`), 256 layers each (Marsaglia & Tsang 2000),\n"
        f"//! read from NumPy {np.__version__}'s compiled `numpy.random._generator` by\n"
        "//! `scripts/record_numpy_ziggurat.py`. Generated: do not edit. The values are NumPy's:\n"
        "//! `numpy.random` is dual-licensed NCSA (Copyright (c) 2019 Kevin Sheppard) and\n"
        "//! BSD-3-Clause (numpy/random/LICENSE.md).\n\n"
        + "\n".join(f(name, vals) for name, vals, f in tables)
    )
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(text)
    print(f"wrote {OUT} (numpy {np.__version__})")


if __name__ == "__main__":
    main()
