"""Design by gradients through IK: the link lengths of an arm that reaches a goal cloud.

The three link lengths of an arm code share a fixed budget (lengths = budget ·
softmax(z)); the objective is the mean of ½‖G − E(q*(G, lengths))‖² over a cloud of
goals, where q* is jaxik's solve (SDLS, all goals in one batched call) and the gradient
with respect to z comes through the solve by the implicit function theorem. Plain
gradient descent from a deliberately poor start (a long last link that cannot fold back
to the goals near the base); the objective, lengths and share of goals reached per step
go to ``link_design.json``, the figure to ``link_design.png``.

    python experiments/link_design.py --out results/link_design
"""

import argparse
import json
import os
import time

import jax

jax.config.update("jax_enable_x64", True)

import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import jaxik as jk  # noqa: E402
from jaxik._jobs.results import provenance, results_folder  # noqa: E402


def goal_cloud(seed: int, count: int) -> np.ndarray:
    """Half the goals far out (radius 2.7–2.95 within ±50° of +y), half close to the
    base (radius 0.2–0.5, in front of it): a long reach and a tight fold at once."""
    rng = np.random.default_rng(seed)
    far = count // 2
    r = np.concatenate([rng.uniform(2.7, 2.95, far), rng.uniform(0.2, 0.5, count - far)])
    a = np.concatenate([rng.uniform(-0.87, 0.87, far), rng.uniform(-1.2, 1.2, count - far)])
    return np.stack([-r * np.sin(a), r * np.cos(a), np.zeros(count)], axis=1)


def with_lengths(arm: jk.Arm, lengths):
    return eqx.tree_at(lambda a: a.links, arm, jnp.zeros_like(arm.links).at[:, 1].set(lengths))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--code", default="HHH")
    p.add_argument("--goals", type=int, default=200)
    p.add_argument("--iterations", type=int, default=30)
    p.add_argument("--step", type=float, default=1.0, help="gradient-descent step in z")
    p.add_argument("--start", default="0.6,0.6,1.8", help="initial lengths (scaled to the budget)")
    p.add_argument("--budget", type=float, default=3.0, help="total link length")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=os.path.join("results", "link_design"))
    args = p.parse_args()

    base = jk.Arm.from_code(args.code)
    goals = jnp.asarray(goal_cloud(args.seed, args.goals))

    def lengths_of(z):
        return args.budget * jax.nn.softmax(z)

    @jax.jit
    def objective(z):
        sol = jk.solve_batch(with_lengths(base, lengths_of(z)), goals, solver="sdls")
        return jnp.mean(0.5 * sol.error**2), sol.error

    value_and_grad = jax.jit(jax.value_and_grad(objective, has_aux=True))
    start = np.array([float(v) for v in args.start.split(",")])
    if start.shape != (len(args.code),) or (start <= 0).any():
        p.error(f"--start needs {len(args.code)} positive lengths, got {args.start!r}")
    z = jnp.log(jnp.asarray(start / start.sum()))
    history = []
    t0 = time.perf_counter()
    for it in range(args.iterations + 1):
        (value, errors), g = value_and_grad(z)
        history.append(
            dict(
                iteration=it,
                objective=float(value),
                lengths=np.asarray(lengths_of(z)).tolist(),
                reached=float(jnp.mean(errors <= 1e-6)),
                grad_norm=float(jnp.linalg.norm(g)),
            )
        )
        print(
            f"{it:3d}  objective {float(value):.5f}  lengths "
            f"{np.round(np.asarray(lengths_of(z)), 3)}  reached {history[-1]['reached']:.3f}"
        )
        if it < args.iterations:
            z = z - args.step * g
    wall = time.perf_counter() - t0
    first, last = history[0], history[-1]
    with results_folder(args.out) as tmp:
        config = vars(args) | {"wall_s": wall}
        with open(os.path.join(tmp, "link_design.json"), "w") as f:
            json.dump({"provenance": provenance(config), "history": history}, f, indent=1)
        fig, axes = plt.subplots(1, 3, figsize=(14, 4.2))
        axes[0].semilogy([max(h["objective"], 1e-16) for h in history], "o-", ms=3)
        axes[0].set_xlabel("gradient step")
        axes[0].set_ylabel("mean ½‖G − E(q*)‖²")
        axes[0].set_title(f"{args.code}, {args.goals} goals, budget {args.budget:g}", fontsize=10)
        for ax, h, name in ((axes[1], first, "before"), (axes[2], last, "after")):
            arm = with_lengths(base, jnp.asarray(h["lengths"]))
            keys = jax.random.split(jax.random.key(1), 6000)
            q = jax.vmap(jk.random_pose, in_axes=(0, None))(keys, arm)
            ws = np.asarray(jax.vmap(lambda x, arm=arm: jk.end_effector(arm, x))(q))
            ax.scatter(ws[:, 0], ws[:, 1], s=1, color="0.8", label="workspace (samples)")
            sol = jk.solve_batch(arm, goals, solver="sdls")
            err = np.asarray(sol.error)
            ok = err <= 1e-6
            g = np.asarray(goals)
            ax.scatter(g[ok, 0], g[ok, 1], s=8, color="tab:green", label="goal reached")
            ax.scatter(g[~ok, 0], g[~ok, 1], s=8, color="tab:red", label="goal missed")
            ax.set_aspect("equal")
            lengths = ", ".join(f"{v:.2f}" for v in h["lengths"])
            ax.set_title(f"{name}: lengths ({lengths}), {ok.mean():.0%} reached", fontsize=10)
        axes[1].legend(fontsize=7, loc="lower left")
        fig.tight_layout()
        fig.savefig(os.path.join(tmp, "link_design.png"), dpi=120)
        plt.close(fig)
    print(
        f"objective {first['objective']:.4f} → {last['objective']:.4f}; reached "
        f"{first['reached']:.1%} → {last['reached']:.1%}; {wall:.1f} s; results in {args.out}/"
    )


if __name__ == "__main__":
    main()
