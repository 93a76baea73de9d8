"""The benchmark scripts (python/bench, run by hand) at least compile and parse their args."""

import pathlib
import py_compile
import subprocess
import sys

import pytest

BENCH = pathlib.Path(__file__).resolve().parents[1] / "bench"
SCRIPTS = sorted(BENCH.glob("*.py"))


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_bench_script_compiles_and_shows_its_help(script: pathlib.Path) -> None:
    py_compile.compile(str(script), doraise=True)
    out = subprocess.run([sys.executable, str(script), "--help"], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "usage" in out.stdout.lower()
