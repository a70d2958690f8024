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


# pages that run the same programs go to one worker, one after the other, so that the
# second reads them from the run's compilation cache (conftest.py; the README's Panda
# example is the page's)
SAME_PROGRAMS = {"README.md": "panda", "docs/robots.md": "panda"}


def _param(path: pathlib.Path):
    name = path.relative_to(ROOT).as_posix()
    group = SAME_PROGRAMS.get(name)
    marks = [pytest.mark.xdist_group(f"docs-{group}")] if group else []
    return pytest.param(path, id=name, marks=marks)


@pytest.mark.parametrize("path", [_param(p) for p in WITH_CODE])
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
