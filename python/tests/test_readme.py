"""README's Python snippet runs as written."""

import pathlib
import re


def test_readme_snippet_runs() -> None:
    readme = pathlib.Path(__file__).resolve().parents[2] / "README.md"
    blocks = re.findall(r"```python\n(.*?)```", readme.read_text(), flags=re.S)
    assert blocks, "README has a ```python block"
    exec(compile(blocks[0], "README.md", "exec"), {})
