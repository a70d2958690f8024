"""float32 with x64 *off* (the JAX default), in a subprocess so that this process keeps
x64 on: jaxik's solvers but jt (whose step shares dls's code path) and two of the four
optimistix solvers (one adapter serves all four) run, stay float32 and converge."""

import json
import os
import subprocess
import sys
import textwrap

import pytest

SCRIPT = textwrap.dedent(
    """
    import json, jax, jax.numpy as jnp, numpy as np
    import jaxik as jk
    assert not jax.config.read("jax_enable_x64")
    out = {}
    arms, goals, labels = jk.mixed_batch(jax.random.key(3), ["HHH", "BHH", "PHB", "BBP"], 8)
    for name in NAMES:
        sol = jk.solve_batch(arms, goals, solver=name, max_steps=150, history=True)
        out[name] = {
            "dtypes": [str(sol.q.dtype), str(sol.error.dtype), str(sol.history.dtype)],
            "success_1e-4": float(np.mean(np.asarray(sol.error) < 1e-4)),
            "finite": bool(jnp.all(jnp.isfinite(sol.q))),
            "within": bool(jnp.all(jax.vmap(jk.within_limits)(arms, sol.q))),
        }
    arm = jk.Arm.from_code("BHH")
    out["arm_dtype"] = str(arm.links.dtype)
    out["fk_dtype"] = str(jk.forward(arm, jnp.ones(5) * 0.1).dtype)
    if "dls" in NAMES:  # the viewer's session in float32: a frame keeps the dtype
        s = jk.Session("BHP", solver="dls", max_steps=20)
        s.move_target(np.asarray(jk.end_effector(s.model, jnp.full((3, 3), 0.2))))
        s.step()
        out["session"] = [str(s.q.dtype), s.error]
    print(json.dumps(out))
    """
)

# Success at 1e-4 on the 32 goals above with 150-step attempts (and restarts) must reach
# these: measured in float32, every solver listed here 1.0.
LEAST = {"lm": 0.95, "jt-buss": 0.95, "dls": 0.95, "sdls": 0.95, "pinv": 0.95,
         "ccd": 0.95, "fabrik": 0.95, "optx-lm": 0.95, "optx-bfgs": 0.95}  # fmt: skip
GROUPS = {
    "own": [
        "lm",
        "jt-buss",
        "dls",
        "sdls",
        "pinv",
        "ccd",
        "fabrik",
    ],  # jt: dls's path, another step
    "optimistix": ["optx-lm", "optx-bfgs"],  # optx-gn, optx-dogleg: the same adapter
}


@pytest.mark.parametrize("group", sorted(GROUPS))
def test_float32_with_x64_off(group):
    env = {"JAX_ENABLE_X64": "0", "JAX_PLATFORMS": "cpu", "PATH": "/usr/bin:/bin"}
    env["XLA_FLAGS"] = os.environ.get("XLA_FLAGS", "")  # conftest's cheaper compile passes
    script = f"NAMES = {GROUPS[group]!r}\n" + SCRIPT
    proc = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=900
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["arm_dtype"] == "float32" and out["fk_dtype"] == "float32"
    for name in GROUPS[group]:
        r = out[name]
        assert r["dtypes"] == ["float32"] * 3, name
        assert r["finite"] and r["within"], name
        assert r["success_1e-4"] >= LEAST.get(name, 0.0), (name, r)
    if "session" in out:
        assert out["session"][0] == "float32" and out["session"][1] < 1e-4, out["session"]
