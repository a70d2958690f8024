"""Every Python code block of the README and of the documentation site (`docs/`) runs:
each file's blocks in order, as one script in a fresh interpreter, so an API change that
breaks an example fails here. (The site's strict build runs in `.ci/run`.)"""

import os
import pathlib
import re
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
BLOCK = re.compile(r"^```python\n(.*?)^```", re.S | re.M)


def blocks(path: pathlib.Path) -> list[str]:
    return BLOCK.findall(path.read_text(encoding="utf-8"))


FILES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
WITH_CODE = [p for p in FILES if blocks(p)]


def test_the_collector_finds_the_examples():
    names = {p.relative_to(ROOT).as_posix() for p in WITH_CODE}
    expected = {"README.md", "docs/getting-started.md", "docs/custom-solver.md"}
    assert expected | {"docs/differentiable.md"} <= names, names


@pytest.mark.parametrize("path", WITH_CODE, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_the_code_blocks_run(path, tmp_path):
    script = tmp_path / "blocks.py"
    script.write_text("\n\n".join(blocks(path)), encoding="utf-8")
    env = {**os.environ, "JAX_PLATFORMS": "cpu", "MPLBACKEND": "Agg"}
    env.pop("JAX_ENABLE_X64", None)  # the blocks choose their dtype themselves
    proc = subprocess.run(
        [sys.executable, str(script)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=900,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr[-4000:]
