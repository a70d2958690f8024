"""Single-call latency of `jaxik.solve`: one arm, one goal, warm (after the first call).

Run: python experiments/latency.py [--solvers lm,dls,jt-buss,optx-lm] [--goals 50] [--sync]
[--keywords] [--passes 1] [--model BHH|panda-pose|humanoid]
``--model``: the BHH arm's position goals (default), the Panda's hand poses (4×4) or the
humanoid's 5 effector positions, each FK of in-limit poses.
Prints the first call (compilation) and the median and p90 of warm calls with
`jax.block_until_ready` on the answer, float64; with ``--sync`` also the median of the
call alone (inline dispatch computes the answer before the call returns; blocking on
the `Solution`'s seven arrays then costs ~11 µs more in Python). ``--passes P`` times
the goals P times, the solvers in turn, and reports the pass with the least median (a
shared machine's quiet spell).
``--keywords`` passes the default settings as keywords (``max_steps``, ``max_restarts``,
``tol``), as a caller who sets any of them does.
``--sync`` runs CPU computations in the calling thread
(``jax_cpu_enable_async_dispatch=False``, set before JAX starts): for one small program
at a time the asynchronous hand-off to XLA's worker threads costs more than the program.
"""

import argparse
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)
if "--sync" in sys.argv:  # before any computation: it is the CPU client's setting
    jax.config.update("jax_cpu_enable_async_dispatch", False)

import numpy as np  # noqa: E402

import jaxik as jk  # noqa: E402


def _problem(model: str, count: int):
    """The model and ``count`` goals: FK of in-limit poses (NumPy arrays)."""
    if model == "BHH":
        arm = jk.Arm.from_code("BHH")
        return arm, np.asarray(jk.reachable_goals(jax.random.key(0), arm, count)[0])
    if model == "panda-pose":
        arm = jk.Arm.from_urdf(jk.PANDA_URDF, tip="panda_hand")
        fk = lambda q: jk.effector_poses(arm, q)[-1]  # noqa: E731
    else:
        arm = jk.humanoid()
        fk = lambda q: jk.effector_positions(arm, q)  # noqa: E731
    keys = jax.random.split(jax.random.key(0), count)
    return arm, np.asarray(jax.vmap(lambda k: fk(jk.random_pose(k, arm)))(keys))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--solvers", default="lm,dls,jt-buss,optx-lm")
    parser.add_argument("--goals", type=int, default=50)
    parser.add_argument("--sync", action="store_true", help="inline CPU dispatch")
    parser.add_argument("--keywords", action="store_true", help="settings as keywords")
    parser.add_argument("--passes", type=int, default=1, help="report the least median")
    parser.add_argument("--model", choices=["BHH", "panda-pose", "humanoid"], default="BHH")
    args = parser.parse_args()
    arm, goals = _problem(args.model, args.goals)
    mode = "inline (--sync)" if args.sync else "asynchronous (default)"
    mode += ", settings as keywords" if args.keywords else ""
    kind = jax.devices()[0].device_kind
    print(f"{args.model}, {args.goals} reachable goals, float64, {kind}, {mode}")
    names, first, runs = args.solvers.split(","), {}, {}
    settings = {}
    for name in names:
        kw = {}
        if args.keywords:
            solver = jk.get_solver(name)
            kw = dict(max_steps=solver.default_max_steps, max_restarts=8, tol=jk.DEFAULT_TOL)
        settings[name] = kw
        t0 = time.perf_counter()
        jax.block_until_ready(jk.solve(arm, goals[0], solver=name, **kw))
        first[name] = time.perf_counter() - t0
    for _ in range(args.passes):
        for name in names:
            kw, times, calls = settings[name], [], []
            for g in goals:
                t0 = time.perf_counter()
                sol = jk.solve(arm, g, solver=name, **kw)
                t1 = time.perf_counter()
                jax.block_until_ready(sol)
                times.append(time.perf_counter() - t0)
                calls.append(t1 - t0)
            runs.setdefault(name, []).append((np.median(times), times, calls))
    for name in names:
        med, times, calls = min(runs[name], key=lambda run: run[0])
        p90 = np.percentile(times, 90) * 1e6
        line = f"{name:>8}: first call {first[name]:5.1f} s, warm median {med * 1e6:6.0f} µs"
        line += f", p90 {p90:6.0f} µs"
        if args.sync:  # inline: the answer is computed when the call returns
            line += f" (the call alone: median {np.median(calls) * 1e6:.0f} µs)"
        print(line)


if __name__ == "__main__":
    main()
