"""The package's one public face: every name in ``__all__`` resolves, and importing
``jaxik`` imports neither JAX nor the viewer layer (names load on first use)."""

import subprocess
import sys

import jaxik as jk


def test_every_public_name_resolves():
    assert sorted(jk.__all__) == sorted(set(jk.__all__))
    assert dir(jk) == sorted(jk.__all__)
    for name in jk.__all__:
        assert getattr(jk, name) is not None, name
    assert not hasattr(jk, "compile_count") and not hasattr(jk, "fast_solve")


def test_import_is_light():
    code = (
        "import sys, jaxik; "
        "print(sorted(m for m in ('jax', 'numpy', 'viser', 'matplotlib') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
