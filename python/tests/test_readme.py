"""README's Python snippets run as written (in a scratch folder: the first one saves a model).

The Ray Tune snippet runs in test_ray.py instead, on the loopback-only cluster there."""

import pathlib
import re
from typing import Any

import pytest


def test_readme_snippets_run(tmp_path: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    readme = pathlib.Path(__file__).resolve().parents[2] / "README.md"
    blocks = re.findall(r"```python\n(.*?)```", readme.read_text(), flags=re.S)
    assert len(blocks) >= 2, "README has its ```python blocks"
    monkeypatch.chdir(tmp_path)
    for i, block in enumerate(blocks):
        if "rlforge.ray" in block:
            continue
        exec(compile(block, f"README.md python block {i}", "exec"), {})
    assert (tmp_path / "ppo_cartpole.safetensors").is_file()
