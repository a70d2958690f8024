"""One device and two agree: the driver splits every batch over the CPU devices
(`shard_map`), in a subprocess with two CPU devices (float64, to rounding)."""

import json
import subprocess
import sys
import textwrap

SCRIPT = textwrap.dedent(
    """
    import json, jax
    jax.config.update("jax_num_cpu_devices", 2)
    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp, numpy as np
    import jaxik as jk
    devices = jax.devices()
    assert len(devices) == 2
    arms, goals, _ = jk.mixed_batch(jax.random.key(5), jk.all_codes(), 3)  # 81: odd
    goals = goals.at[::9].multiply(4.0)  # some unreachable lanes restart
    out = {}
    for name in ("lm", "dls", "optx-lm"):
        one = jk.solve_batch(arms, goals, solver=name, devices=devices[:1])
        two = jk.solve_batch(arms, goals, solver=name)
        out[name] = {
            "q": float(jnp.abs(one.q - two.q).max()),
            "error": float(jnp.abs(one.error - two.error).max()),
            "same_converged": bool(jnp.all(one.converged == two.converged)),
            "same_steps": bool(jnp.all(one.steps == two.steps)),
            "converged": float(jnp.mean(two.converged)),
            "restarted": int(jnp.sum(two.restarts > 0)),
        }
    paths = goals[:, None] + jnp.linspace(0.0, 0.2, 5)[None, :, None]
    m = jk.follow_batch(arms, paths, solver="dls", steps=5)
    ref = jax.tree_util.tree_map(lambda x: x[:40], m)
    m1 = jk.follow_batch(
        jax.tree_util.tree_map(lambda x: x[:40], arms), paths[:40], solver="dls", steps=5
    )
    out["follow"] = float(jnp.abs(ref.q - m1.q).max())
    print(json.dumps(out))
    """
)


def test_one_and_two_devices_agree():
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=900
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    for name in ("lm", "dls", "optx-lm"):
        r = out[name]
        assert r["q"] < 1e-9 and r["error"] < 1e-12, (name, r)
        assert r["same_converged"] and r["same_steps"], (name, r)
        assert r["restarted"] > 0 and r["converged"] > 0.8, (name, r)
    assert out["follow"] < 1e-9  # a run's frames do not depend on the batch around it
