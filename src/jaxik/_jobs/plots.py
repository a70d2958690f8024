"""Figures of a sweep (made only from its results folder, no solving here) and of a bench."""

import itertools
import json
import os
import shutil
import tempfile

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .._registry import look  # noqa: E402
from .render import draw_arm, set_equal_box  # noqa: E402

FIGURES = [
    "convergence",
    "convergence_grid",
    "success_heatmap",
    "error_cdf",
    "jacobian_check",
    "seed_hhh",
    "seed_bhh_views",
    "seed_phh",
]


def load(folder: str):
    try:
        with open(os.path.join(folder, "results.json")) as f:
            results = json.load(f)
        hist = dict(np.load(os.path.join(folder, "histories.npz")))
        with open(os.path.join(folder, "poses.json")) as f:
            poses = json.load(f)
    except FileNotFoundError as exc:
        raise ValueError(
            f"{folder!r} is not a sweep results folder: {exc.filename} missing"
        ) from None
    except (json.JSONDecodeError, ValueError, OSError) as exc:
        raise ValueError(f"{folder!r}: cannot read the results ({exc})") from None
    return results, hist, poses


def _save(fig, folder, name):
    for ext in ("png", "pdf"):
        fig.savefig(os.path.join(folder, f"{name}.{ext}"), dpi=130, bbox_inches="tight")
    plt.close(fig)


def _solvers(results):
    return list(dict.fromkeys(r["solver"] for r in results["rows"]))


def _codes(results):
    return list(dict.fromkeys(r["code"] for r in results["rows"]))


def _band(ax, q, label):
    steps = np.arange(q.shape[1])
    floor = 1e-17
    line = look(label)
    ax.fill_between(
        steps, np.maximum(q[0], floor), np.maximum(q[2], floor), color=line["color"], alpha=0.12
    )
    ax.plot(steps, np.maximum(q[1], floor), label=label, lw=1.4, **line)


def convergence(results, hist, folder):
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for s in _solvers(results):
        _band(ax, hist[f"{s}/all"], s)
    ax.set_yscale("log")
    ax.set_xscale("symlog", linthresh=10)
    ax.set_xlim(0, None)
    ax.axhline(1e-6, color="0.5", ls="--", lw=0.8)
    ax.set_xlabel("step")
    ax.set_ylabel("‖G − E‖ (median, IQR band)")
    ax.set_title("Convergence on reachable goals, all codes")
    ax.legend(fontsize=8, ncol=3)
    _save(fig, folder, "convergence")


def convergence_grid(results, hist, folder):
    codes = _codes(results)
    cols = 9 if len(codes) > 9 else len(codes)
    rows = int(np.ceil(len(codes) / cols))
    fig, axes = plt.subplots(
        rows, cols, figsize=(2.1 * cols, 2.0 * rows), sharey=True, squeeze=False
    )
    for ax, code in zip(axes.flat, codes, strict=False):
        for s in _solvers(results):
            q = hist[f"{s}/code/{code}"]
            ax.plot(np.arange(q.shape[1]), np.maximum(q[1], 1e-17), lw=1, label=s, **look(s))
        ax.set_yscale("log")
        ax.set_xscale("symlog", linthresh=10)
        ax.set_xlim(0, None)
        ax.set_title(code, fontsize=9)
        ax.tick_params(labelsize=6)
    for ax in list(axes.flat)[len(codes) :]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=5)
    fig.suptitle("Median error vs step, per code")
    _save(fig, folder, "convergence_grid")


def _matrix(results, key):
    codes, solvers = _codes(results), _solvers(results)
    M = np.full((len(codes), len(solvers)), np.nan)
    for r in results["rows"]:
        M[codes.index(r["code"]), solvers.index(r["solver"])] = r[key]
    return codes, solvers, M


def success_heatmap(results, folder):
    codes, solvers, M = _matrix(results, "success_1e-6")
    fig, ax = plt.subplots(figsize=(1.0 + 0.75 * len(solvers), 0.8 + 0.32 * len(codes)))
    im = ax.imshow(M, vmin=0, vmax=1, cmap="viridis", aspect="auto")
    ax.set_xticks(range(len(solvers)), solvers, rotation=45, ha="right")
    ax.set_yticks(range(len(codes)), codes, fontsize=7)
    for i in range(len(codes)):
        for j in range(len(solvers)):
            ax.text(
                j,
                i,
                f"{100 * M[i, j]:.0f}",
                ha="center",
                va="center",
                fontsize=6,
                color="white" if M[i, j] < 0.6 else "black",
            )
    fig.colorbar(im, ax=ax, label="success at 1e-6")
    ax.set_title("Success rate (%) on reachable goals")
    _save(fig, folder, "success_heatmap")


def error_cdf(results, hist, folder):
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for s in _solvers(results):
        e = np.sort(np.maximum(hist[f"{s}/final_errors"], 1e-17))
        ax.plot(e, np.arange(1, len(e) + 1) / len(e), label=s)
    ax.set_xscale("log")
    ax.axvline(1e-6, color="0.5", ls="--", lw=0.8)
    ax.set_xlabel("final error ‖G − E‖")
    ax.set_ylabel("fraction of reachable goals")
    ax.set_title("Final-error CDF")
    ax.legend(fontsize=8)
    _save(fig, folder, "error_cdf")


def jacobian_check(results, folder):
    rows = results["jacobian_check"]
    codes = [r["code"] for r in rows]
    a = np.maximum([r["max_abs_autodiff_vs_analytic"] for r in rows], 1e-18)
    t = np.maximum([r["max_abs_tangent_vs_analytic"] for r in rows], 1e-18)
    fig, ax = plt.subplots(figsize=(9, 3.5))
    x = np.arange(len(codes))
    ax.bar(x - 0.2, a, 0.4, label="|J_autodiff − J_analytic·M|")
    ax.bar(x + 0.2, t, 0.4, label="|J_tangent − J_analytic|")
    ax.set_yscale("log")
    ax.set_xticks(x, codes, rotation=90, fontsize=7)
    ax.set_ylabel(f"max abs over {rows[0]['poses']} poses")
    ax.set_title("Jacobian check: autodiff vs the report's cross-product columns")
    ax.legend(fontsize=8)
    _save(fig, folder, "jacobian_check")


def _pose(poses, name):
    for p in poses:
        if p["name"] == name:
            return p
    raise ValueError(f"poses.json has no pose {name!r}")


def seed_figures(poses, folder):
    p = _pose(poses, "hhh")
    fig = plt.figure(figsize=(5, 5))
    ax = fig.add_subplot(projection="3d")
    draw_arm(ax, p["positions"], p["code"], p["goal"], title=f"HHH, error {p['error']:.1e}")
    set_equal_box(ax, [p["positions"], p["goal"]])
    ax.view_init(elev=90, azim=-90)
    ax.legend(fontsize=7, loc="upper left")
    _save(fig, folder, "seed_hhh")

    p = _pose(poses, "bhh")
    fig = plt.figure(figsize=(10, 5))
    for k, (elev, azim) in enumerate([(20, -60), (5, 20)]):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        draw_arm(
            ax,
            p["positions"],
            p["code"],
            p["goal"],
            title=f"BHH, view {k + 1} (elev {elev}°, azim {azim}°)",
        )
        set_equal_box(ax, [p["positions"], p["goal"]])
        ax.view_init(elev=elev, azim=azim)
    ax.legend(fontsize=7, loc="upper left")
    fig.suptitle(f"Ball–hinge–hinge: a non-planar solution (error {p['error']:.1e})")
    _save(fig, folder, "seed_bhh_views")

    fig = plt.figure(figsize=(10, 5))
    for k, name in enumerate(["phh_stretched", "phh_shrunk"]):
        p = _pose(poses, name)
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        d = p["q"][0]
        draw_arm(
            ax,
            p["positions"],
            p["code"],
            p["goal"],
            title=f"PHH: prismatic d = {d:+.2f} (link {1 + d:.2f}), error {p['error']:.0e}",
        )
        set_equal_box(ax, [p["positions"], p["goal"]])
        ax.view_init(elev=90, azim=-90)
    ax.legend(fontsize=7, loc="upper left")
    _save(fig, folder, "seed_phh")


def plot_results(folder: str) -> list[str]:
    """Make every figure from a results folder; returns the PNG paths. The figures are
    made in a temporary folder beside them and moved in only when all are made, so files
    of the wrong shape leave the old figures as they were (and a one-line ValueError)."""
    results, hist, poses = load(folder)
    try:
        tmp = tempfile.mkdtemp(prefix=".jaxik-plots-", dir=folder)
    except OSError as exc:
        raise ValueError(f"cannot write the figures into {folder!r}: {exc.strerror}") from None
    try:
        try:
            convergence(results, hist, tmp)
            convergence_grid(results, hist, tmp)
            success_heatmap(results, tmp)
            error_cdf(results, hist, tmp)
            jacobian_check(results, tmp)
            seed_figures(poses, tmp)
        except (KeyError, IndexError, TypeError, AttributeError, ValueError) as exc:
            what = f"{type(exc).__name__}: {exc}"
            raise ValueError(
                f"{folder!r}: the results files do not have a sweep's shape ({what})"
            ) from None
        for name in sorted(os.listdir(tmp)):
            os.replace(os.path.join(tmp, name), os.path.join(folder, name))
    finally:
        plt.close("all")
        shutil.rmtree(tmp, ignore_errors=True)
    return [os.path.join(folder, f"{n}.png") for n in FIGURES]


def plot_bench(results: dict, folder: str) -> str:
    """Solves/s against batch size: a panel per problem (columns) and dtype (rows), each
    peer that ran the problem as a line."""
    rows = [r for r in results["rows"] if "solves_per_s" in r]
    problems = list(dict.fromkeys(r["problem"] for r in rows))
    dtypes = sorted({r["dtype"] for r in rows})
    fig, axes = plt.subplots(
        len(dtypes), len(problems), figsize=(4 * len(problems), 3.4 * len(dtypes)), squeeze=False
    )
    solvers = list(dict.fromkeys(r["solver"] for r in rows))
    for (i, dtype), (j, problem) in itertools.product(enumerate(dtypes), enumerate(problems)):
        ax = axes[i][j]
        for s in solvers:
            mine = (
                r for r in rows if (r["solver"], r["problem"], r["dtype"]) == (s, problem, dtype)
            )
            rs = sorted(mine, key=lambda r: r["batch"])
            if rs:
                x, y = [r["batch"] for r in rs], [r["solves_per_s"] for r in rs]
                ax.loglog(x, y, label=s, **{**look(s), "markevery": 1})
        for p in results["peers"]:  # a peer's one-at-a-time rate, on its own problem
            if "solves_per_s" in p and p.get("problem", "HHH") == problem:
                ax.axhline(p["solves_per_s"], ls=":", color="k", lw=1)
                # at the panel's left edge (x in axes units), whatever batches it shows
                edge = ax.get_yaxis_transform()
                ax.text(0.02, p["solves_per_s"] * 1.1, p["peer"], fontsize=7, transform=edge)
        ax.set_title(f"{problem}, {dtype}", fontsize=10)
        ax.set_xlabel("batch size")
        ax.set_ylabel("solves / s")
    axes[0][0].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    path = os.path.join(folder, "throughput.png")
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
