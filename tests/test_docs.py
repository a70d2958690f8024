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
    # the shared example is still there, and the page keeps a block of its own
    assert len(_own_blocks(ROOT / "docs/robots.md")) < len(blocks(ROOT / "docs/robots.md"))
    assert _own_blocks(ROOT / "docs/robots.md")


def _param(path: pathlib.Path):
    return pytest.param(path, id=path.relative_to(ROOT).as_posix())


# A page whose example is another page's, verbatim: those blocks ran there, after the
# same set-up (both pages' first block enables float64), so they are not compiled and
# run twice (the Panda example, ~60 s of compilation).
SAME_EXAMPLE = {"docs/robots.md": "README.md"}


def _own_blocks(path: pathlib.Path) -> list[str]:
    other = SAME_EXAMPLE.get(path.relative_to(ROOT).as_posix())
    ran = blocks(ROOT / other) if other else []
    return [b for b in blocks(path) if b not in ran]


@pytest.mark.parametrize("path", [_param(p) for p in WITH_CODE])
def test_the_code_blocks_run(path, tmp_path):
    script = tmp_path / "blocks.py"
    script.write_text("\n\n".join(_own_blocks(path)), encoding="utf-8")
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
