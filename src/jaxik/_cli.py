"""The ``jaxik`` command line: ``sweep`` (the main job), ``plot``, ``animate``, ``track``,
``bench`` and ``view``.

Errors in the user's input end with a one-line message and exit status 2, never a
traceback.
"""

import argparse
import math
import os
import sys

from ._cache import NO_CACHE_ENV, cli_cache, default_cache_dir
from ._vocabulary import DEFAULT_SOLVER

DEFAULT_OUT = os.path.join("results", "sweep")


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2 (argparse prints usage otherwise)
        self.exit(2, f"jaxik: error: {message}\n")


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be ≥ 1, got {value}")
    return value


def _csv(text: str) -> tuple[str, ...]:
    return tuple(t.strip() for t in text.split(",") if t.strip())


def _floats(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(t) for t in _csv(text))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers, got {text!r}"
        ) from None
    if not values or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected finite numbers, got {text!r}")
    return values


def _ints(text: str) -> tuple[int, ...]:
    return tuple(_positive_int(t) for t in _csv(text))


def _overwrite(parser) -> None:
    parser.add_argument(
        "--overwrite",
        action="store_true",
        help="replace an earlier results folder of this job (only jaxik's own files)",
    )


def _cache_flag(parser) -> None:
    parser.add_argument(
        "--no-cache",
        action="store_true",
        help="compile without JAX's persistent compilation cache (default: on, in "
        f"{default_cache_dir()}; also off with {NO_CACHE_ENV}=1)",
    )


def _processes(parser) -> None:
    group = parser.add_argument_group(
        "several processes (jax.distributed; run the same command in each)"
    )
    group.add_argument("--coordinator", default=None, help="process 0's HOST:PORT")
    group.add_argument("--processes", type=_positive_int, default=None, help="how many")
    group.add_argument(
        "--process-id", type=int, default=None, help="this one's index, 0 writes the results"
    )


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="jaxik", description="Differentiable, JIT-compiled IK in JAX.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    sw = sub.add_parser("sweep", help="every solver on all 27 arm codes; results + figures")
    sw.add_argument(
        "--targets",
        type=_positive_int,
        default=None,
        help="reachable goals per code (default 20; --full: 10000)",
    )
    sw.add_argument(
        "--unreachable",
        type=int,
        default=None,
        help="unreachable goals per code (default 5; --full: 1000)",
    )
    sw.add_argument("--seed", type=int, default=0)
    sw.add_argument("--dtype", choices=["float32", "float64"], default="float64")
    sw.add_argument("--solvers", type=_csv, default=None, help="comma-separated short names")
    sw.add_argument("--codes", type=_csv, default=None, help="comma-separated arm codes")
    sw.add_argument("--urdf", default=None, help="sweep a URDF's chain instead (with --tip)")
    sw.add_argument("--tip", default=None, help="the --urdf chain's tip link")
    sw.add_argument(
        "--ball-limits",
        choices=["angle", "swing-twist"],
        default="angle",
        help="a ball joint's limit: |ω| ≤ 120° (default), or a 60° swing cone and ±90° twist",
    )
    sw.add_argument(
        "--max-steps",
        type=_positive_int,
        default=None,
        help="step budget of every solver (default: each solver's own)",
    )
    sw.add_argument("--out", default=DEFAULT_OUT, help=f"results folder (default {DEFAULT_OUT})")
    _overwrite(sw)
    _cache_flag(sw)
    sw.add_argument("--full", action="store_true", help="a large run: 10,000 goals per code")
    sw.add_argument("--no-progress", action="store_true")
    _processes(sw)

    pl = sub.add_parser("plot", help="remake the figures of a results folder")
    pl.add_argument("folder")

    an = sub.add_parser("animate", help="a motion between two key poses or goals: GIF + arrays")
    an.add_argument("--code", default="BHH", help="arm code over H/P/B (default BHH)")
    an.add_argument("--start", type=_floats, help="start key pose, flat joint values")
    an.add_argument("--end", type=_floats, help="end key pose (default: a random pose, --seed)")
    an.add_argument("--start-goal", type=_floats, help="start key as a goal x,y,z (IK-solved)")
    an.add_argument("--end-goal", type=_floats, help="end key as a goal x,y,z")
    an.add_argument("--frames", type=_positive_int, default=60)
    an.add_argument("--mode", choices=["joint", "task", "both"], default="both")
    an.add_argument("--timing", choices=["minimum-jerk", "linear"], default="minimum-jerk")
    an.add_argument(
        "--solver", default=DEFAULT_SOLVER, help=f"task-space solver (default {DEFAULT_SOLVER})"
    )
    an.add_argument(
        "--max-steps", type=_positive_int, default=50, help="step budget a frame (default 50)"
    )
    an.add_argument("--seed", type=int, default=3)
    an.add_argument("--dtype", choices=["float32", "float64"], default="float64")
    an.add_argument("--out", default=os.path.join("results", "animate"))
    _overwrite(an)
    _cache_flag(an)

    be = sub.add_parser("bench", help="throughput, compile time, success; vs optimistix and peers")
    be.add_argument("--quick", action="store_true", help="float32, lm, dls, optimistix (~2 min)")
    be.add_argument("--dtypes", type=_csv, default=None, help="float32,float64")
    be.add_argument("--solvers", type=_csv, default=None, help="lm,dls,optimistix,…")
    be.add_argument("--sizes", type=_ints, default=None, help="batch sizes, e.g. 1,100,10000")
    be.add_argument(
        "--problems",
        type=_csv,
        default=None,
        help="HHH,mixed,panda-position,panda-pose,zyy (default); "
        "also humanoid-position,humanoid-pose",
    )
    be.add_argument("--peers", type=_csv, default=None, help="ikpy,rtb,mink or none")
    be.add_argument(
        "--protocol",
        choices=["pyroki", "trac-ik"],
        default=None,
        help="a published benchmark's rules instead of the problems: pyroki (Panda, batches "
        "1–2,000, 5 mm / 0.05 rad) or trac-ik (Panda and iiwa14, one query at a time, 1e-5, "
        "5 ms); with --quick fewer goals",
    )
    be.add_argument("--urdf", default=None, help="a URDF file: problems urdf-position,urdf-pose")
    be.add_argument("--tip", default=None, help="the --urdf chain's tip link")
    be.add_argument(
        "--inline-dispatch",
        action="store_true",
        help="run one-device programs in the calling thread (jax_cpu_enable_async_dispatch"
        "=False): halves a single solve's latency",
    )
    be.add_argument("--out", default=os.path.join("results", "bench"))
    _overwrite(be)

    tr = sub.add_parser("track", help="solvers tracking a moving goal, k steps a frame at most")
    tr.add_argument("--codes", type=_csv, default=("HHH", "BHH", "PHH"))
    tr.add_argument("--paths", type=_csv, default=("circle", "eight", "outside"))
    tr.add_argument("--solvers", type=_csv, default=None, help="default: every live solver (8)")
    tr.add_argument(
        "--max-steps", type=_ints, default=(1, 3, 10), help="step budgets a frame, e.g. 1,3,10"
    )
    tr.add_argument("--frames", type=_positive_int, default=200)
    tr.add_argument("--dtype", choices=["float32", "float64"], default="float64")
    tr.add_argument("--out", default=os.path.join("results", "track"))
    _overwrite(tr)
    _cache_flag(tr)
    tr.add_argument("--no-progress", action="store_true")

    rt = sub.add_parser(
        "retarget", help="a BVH clip's effector motion solved on a skeleton: BVH, CSV, GIF"
    )
    rt.add_argument("clip", help="the BVH clip to retarget")
    rt.add_argument(
        "--onto", default=None, help="the target skeleton, .bvh or .urdf (default: the clip's)"
    )
    rt.add_argument(
        "--effectors",
        type=_csv,
        default=(),
        help="a URDF target's effectors as name=link pairs (names the clip's effectors)",
    )
    rt.add_argument("--solver", default=DEFAULT_SOLVER, help=f"solver (default {DEFAULT_SOLVER})")
    rt.add_argument(
        "--max-steps", type=_positive_int, default=50, help="step budget a frame (default 50)"
    )
    rt.add_argument("--dtype", choices=["float32", "float64"], default="float64")
    rt.add_argument("--out", default=os.path.join("results", "retarget"))
    _overwrite(rt)
    _cache_flag(rt)

    vi = sub.add_parser("view", help="the interactive viewer in a web browser (viewer extra)")
    vi.add_argument("--code", default=None, help="arm code over H/P/B (default HHH)")
    vi.add_argument(
        "--urdf",
        default=None,
        help="view a URDF instead: its chain to --tip, or its tree with --effectors",
    )
    vi.add_argument("--tip", default=None, help="the --urdf chain's tip link")
    vi.add_argument(
        "--effectors",
        type=_csv,
        default=(),
        help="the --urdf tree's effectors as name=link pairs, one target each",
    )
    vi.add_argument(
        "--base", default=None, help="where the --urdf model starts (default: its root)"
    )
    vi.add_argument(
        "--bvh", default=None, help="view a BVH file's skeleton, one target per End Site"
    )
    vi.add_argument(
        "--pose", action="store_true", help="each target is a full pose (turn it by its rings)"
    )
    vi.add_argument(
        "--up-axis",
        choices=["+y", "+z"],
        default=None,
        help="the vertical (default: +y for --code, +z for --urdf, a --bvh file's tallest)",
    )
    vi.add_argument(
        "--solver", default=DEFAULT_SOLVER, help=f"live solver (default {DEFAULT_SOLVER})"
    )
    vi.add_argument(
        "--max-steps", type=_positive_int, default=10, help="step budget a frame (default 10)"
    )
    vi.add_argument("--alpha", type=float, default=0.05, help="Jᵀ's fixed step α (solver jt)")
    vi.add_argument("--damping", type=float, default=0.05, help="DLS damping λ (solver dls)")
    vi.add_argument("--tol", type=float, default=1e-6, help="a frame stops at error ≤ tol")
    vi.add_argument("--host", default="127.0.0.1", help="address to serve on (default 127.0.0.1)")
    vi.add_argument("--port", type=int, default=8080, help="port (default 8080; 0: any free)")
    _cache_flag(vi)
    vi.add_argument("--dtype", choices=["float32", "float64"], default="float64")
    return parser


def _view(args) -> int:
    import jax

    jax.config.update("jax_enable_x64", args.dtype == "float64")
    cli_cache(args.no_cache)
    from ._viewer.server import check_address, serve
    from ._viewer.session import Session

    check_address(args.host, args.port)
    model = _view_model(args)
    session = Session(
        args.code,
        model=model,
        pose=args.pose,
        solver=args.solver,
        max_steps=args.max_steps,
        alpha=args.alpha,
        damping=args.damping,
        tol=args.tol,
    )
    up_axis = args.up_axis
    if up_axis is None and args.bvh is not None:
        from ._viewer.server import tallest_axis

        up_axis = tallest_axis(session)
    serve(session, args.host, args.port, up_axis)
    return 0


def _view_model(args):
    """The model ``jaxik view`` shows: None (the report's arm, ``--code``), a URDF's chain
    (``--urdf --tip``) or tree (``--urdf --effectors``), or a BVH file's skeleton."""
    given = [flag for flag, v in (("--code", args.code), ("--urdf", args.urdf),
                                  ("--bvh", args.bvh)) if v is not None]  # fmt: skip
    if len(given) > 1:
        raise ValueError(f"give one of --code, --urdf and --bvh, not {' and '.join(given)}")
    if args.urdf is None and (args.tip is not None or args.base is not None or args.effectors):
        raise ValueError("--tip, --effectors and --base describe a --urdf FILE")
    if args.bvh is not None:
        from ._skeleton import Skeleton

        return Skeleton.from_bvh(args.bvh)[0]
    if args.urdf is None:
        return None
    if (args.tip is None) == (not args.effectors):
        raise ValueError(
            "--urdf FILE takes --tip LINK (a chain) or --effectors name=link,... (a tree)"
        )
    if args.tip is not None:
        from ._arm import Arm

        return Arm.from_urdf(args.urdf, tip=args.tip, base=args.base)
    from ._skeleton import Skeleton
    from ._urdf import effector_links

    return Skeleton.from_urdf(args.urdf, effectors=effector_links(args.effectors), base=args.base)


def _sweep(args) -> int:
    import jax

    from ._jobs import processes

    several = processes.check(args.coordinator, args.processes, args.process_id)
    jax.config.update("jax_enable_x64", args.dtype == "float64")
    cli_cache(args.no_cache)
    if several:
        processes.start(args.coordinator, args.processes, args.process_id)
    from ._jobs.sweep import SweepConfig, run_sweep

    targets = args.targets or (10_000 if args.full else 20)
    unreachable = args.unreachable if args.unreachable is not None else (1000 if args.full else 5)
    kwargs = {}
    if args.solvers is not None:
        kwargs["solvers"] = args.solvers
    if args.codes is not None:
        kwargs["codes"] = tuple(c.upper() for c in args.codes)
    if args.urdf is not None or args.tip is not None:
        kwargs.update(urdf=args.urdf, tip=args.tip)
        if args.urdf is not None and args.tip is not None and args.codes is None:
            from ._arm import Arm

            kwargs["codes"] = (Arm.from_urdf(args.urdf, tip=args.tip).code,)
    config = SweepConfig(
        targets=targets,
        unreachable=unreachable,
        seed=args.seed,
        dtype=args.dtype,
        max_steps=args.max_steps,
        ball_limits=args.ball_limits,
        **kwargs,
    )
    lead = not several or args.process_id == 0
    results = run_sweep(
        config, args.out, show_progress=lead and not args.no_progress, overwrite=args.overwrite
    )
    if lead:
        _print_summary(results, args.out)
    return 0


def _print_summary(results, out) -> None:
    rows = results["rows"]
    solvers = list(dict.fromkeys(r["solver"] for r in rows))
    print(
        f"\n{results['n_goals']} goals ({len(set(r['code'] for r in rows))} codes), "
        f"dtype {results['provenance']['config']['dtype']}"
    )
    print(
        f"{'solver':>8} {'succ@1e-6':>10} {'succ@1e-3':>10} {'worst code':>16} "
        f"{'med steps':>9} {'solves/s':>10} {'compile s':>9} {'compiles':>8}"
    )
    for s in solvers:
        rs = [r for r in rows if r["solver"] == s]
        n = sum(r["n_reachable"] for r in rs)
        s6 = sum(r["success_1e-6"] * r["n_reachable"] for r in rs) / n
        s3 = sum(r["success_1e-3"] * r["n_reachable"] for r in rs) / n
        worst = min(rs, key=lambda r: r["success_1e-6"])
        t = results["timings"][s]
        med = sorted(r["median_steps"] for r in rs)[len(rs) // 2]
        worst_text = "—" if s6 == 1.0 else f"{worst['code']} {worst['success_1e-6']:.2f}"
        print(
            f"{s:>8} {s6:>10.4f} {s3:>10.4f} {worst_text:>16} "
            f"{med:>9.0f} {t['solves_per_s']:>10.0f} {t['compile_s']:>9.1f} {t['compilations']:>8}"
        )
    print(f"results and figures in {out}/")


def _plot(args) -> int:
    from ._jobs.plots import plot_results

    paths = plot_results(args.folder)
    print("\n".join(paths))
    return 0


def _animate(args) -> int:
    import jax

    jax.config.update("jax_enable_x64", args.dtype == "float64")
    cli_cache(args.no_cache)
    from ._jobs.animation import MODES, AnimateConfig, run_animation

    config = AnimateConfig(
        code=args.code.upper(),
        start=args.start,
        end=args.end,
        start_goal=args.start_goal,
        end_goal=args.end_goal,
        frames=args.frames,
        modes=MODES if args.mode == "both" else (args.mode,),
        timing=args.timing,
        solver=args.solver,
        max_steps=args.max_steps,
        seed=args.seed,
        dtype=args.dtype,
    )
    results = run_animation(config, args.out, overwrite=args.overwrite)
    for mode, s in results["summary"].items():
        print(
            f"{mode:>5}: max IK error {s['max_error']:.2e}, final {s['final_error']:.2e}, "
            f"largest joint move per frame {s['max_joint_move_per_frame']:.3f}"
        )
    keys = next(iter(results["summary"].values()))
    if args.start_goal is not None:
        e0, e1 = keys["key_error"]
        print(f" keys: start goal error {e0:.2e}, end goal error {e1:.2e}")
    if not all(keys["key_converged"]):
        from ._motion import unreached_keys

        note = unreached_keys(keys["key_error"], keys["key_converged"])
        print(f"jaxik: warning: {note}", file=sys.stderr)
    print("\n".join(results["files"] + [os.path.join(args.out, "motion.npz")]))
    return 0


def _retarget(args) -> int:
    import jax

    jax.config.update("jax_enable_x64", args.dtype == "float64")
    cli_cache(args.no_cache)
    from ._jobs.retarget import RetargetConfig, run_retarget

    config = RetargetConfig(
        clip=args.clip,
        onto=args.onto,
        effectors=tuple(args.effectors),
        solver=args.solver,
        max_steps=args.max_steps,
        dtype=args.dtype,
    )
    results = run_retarget(config, args.out, overwrite=args.overwrite)
    s = results["summary"]
    print(
        f"{s['frames']} frames, effectors {', '.join(s['shared_effectors'])} (scale "
        f"{s['scale']:.3g}): max error {s['max_effector_error']:.2e}, "
        f"{100 * s['frames_within_tol']:.1f}% of frames within tol"
    )
    print("\n".join(results["files"]))
    return 0


def _bench_protocol(args, config) -> int:
    """``jaxik bench --protocol``: run it and print its table."""
    import dataclasses

    from ._jobs.bench import run_bench

    changes: dict = {k: v for k, v in dict(dtypes=args.dtypes, solvers=args.solvers).items() if v}
    if args.peers is not None:
        changes["peers"] = () if args.peers == ("none",) else args.peers
    if args.inline_dispatch:
        changes["inline_dispatch"] = True
    config = dataclasses.replace(config, **changes)
    results = run_bench(config, args.out, overwrite=args.overwrite)
    p = results["protocol"]
    pct = f"p{p['percentile']:g}"
    print(
        f"protocol {p['name']} ({p['source']}): success = position < {p['position_tol']:g} m "
        f"and angle < {p['angle_tol']:g} rad"
        + (f" within {p['budget_s'] * 1e3:g} ms a query" if p["budget_s"] else "")
    )
    print(
        "jaxik: its defaults (tol 1e-6, restart rounds from random poses), "
        "from the middle of the limits (its start pose, and the peers')"
    )
    print(
        f"{'arm':>7} {'who':>8} {'dtype':>8} {'goals':>6} {'success':>8} {'ms':>9} "
        f"{'solves/s':>10} {pct + ' pos mm':>12} {pct + ' rad':>10}"
    )
    for r in results["rows"] + results["peers"]:
        who = r.get("solver") or r["peer"]
        if "skipped" in r:
            print(f"{r['arm']:>7} {who:>8}  skipped: {r['skipped']}")
            continue
        ms = r.get("median_call_ms", r.get("mean_query_ms"))
        pos, ang = r[f"{pct}_position_error_mm"], r[f"{pct}_angle_error_rad"]
        print(
            f"{r['arm']:>7} {who:>8} {r.get('dtype', 'float64'):>8} {r['goals']:>6} "
            f"{r['success']:>8.4f} {ms:>9.3f} {r['solves_per_s']:>10,.0f} "
            f"{pos if pos is None else f'{pos:.2e}':>12} {ang if ang is None else f'{ang:.2e}':>10}"
        )
    print("ms: a batch call's median (pyroki) or the mean time a query (trac-ik)")
    print(os.path.join(args.out, "bench.json"))
    return 0


def _bench(args) -> int:
    import dataclasses

    from ._jobs.bench import BenchConfig, run_bench

    if args.protocol is not None:
        named = dict(problems=args.problems, sizes=args.sizes, urdf=args.urdf, tip=args.tip)
        given = [f"--{k}" for k, v in named.items() if v is not None]
        if given:
            raise ValueError(f"--protocol sets the arms, goals and sizes: drop {', '.join(given)}")
        return _bench_protocol(args, BenchConfig.protocol_config(args.protocol, args.quick))
    config = BenchConfig.quick_config() if args.quick else BenchConfig()
    changes = {
        k: v
        for k, v in dict(
            dtypes=args.dtypes, solvers=args.solvers, sizes=args.sizes, problems=args.problems
        ).items()
        if v is not None
    }
    if args.peers is not None:
        changes["peers"] = () if args.peers == ("none",) else args.peers
    if args.inline_dispatch:
        changes["inline_dispatch"] = True
    if args.urdf is not None or args.tip is not None:
        changes.update(urdf=args.urdf, tip=args.tip)
        if args.problems is None:
            changes["problems"] = ("urdf-position", "urdf-pose")
    config = dataclasses.replace(config, **changes)
    results = run_bench(config, args.out, overwrite=args.overwrite)
    print(
        f"{'problem':>7} {'dtype':>8} {'solver':>8} {'batch':>9} {'solves/s':>11} "
        f"{'succ@1e-6':>9} {'steps':>6} {'compile s':>9} {'cpu/wall':>8} {'RSS MB':>7}"
    )
    for r in results["rows"]:
        head = f"{r['problem']:>7} {r['dtype']:>8} {r['solver']:>8} {r['batch']:>9}"
        if "skipped" in r:
            print(f"{head}  skipped: {r['skipped']}")
            continue
        print(
            f"{head} {r['solves_per_s']:>11,.0f} {r['success_1e6']:>9.4f} {r['mean_steps']:>6.1f} "
            f"{r['compile_s']:>9.2f} {r['cpu_per_wall']:>8.2f} {r['peak_rss_mb']:>7.0f}"
        )
    for r in results["rows"]:
        if "latency_median_us" in r:
            print(
                f"jk.solve {r['problem']} {r['dtype']} {r['solver']}: warm median "
                f"{r['latency_median_us']:.0f} µs, p90 {r['latency_p90_us']:.0f} µs "
                f"({'inline' if config.inline_dispatch else 'asynchronous'} dispatch)"
            )
    for p in results["peers"]:
        if "skipped" in p:
            print(f"peer {p['peer']}: skipped, {p['skipped']}")
        else:
            print(
                f"peer {p['peer']} {p['version']}: {p['solves_per_s']:,.0f} solves/s, "
                f"success@1e-6 {p['success_1e6']:.4f} ({p['goals']} {p['problem']} goals, "
                "one at a time)"
            )
    for key, v in results.items():
        if key.startswith("speedups_vs_optimistix"):
            cells = ", ".join(f"{s} {r['ratio']:.0f}×" for s, r in v.items())
            print(f"{key} (batch {next(iter(v.values()))['optimistix']['batch']}): {cells}")
        elif key.startswith("speedup_vs_"):
            print(f"{key}: {v['ratio']:.1f}×")
    print(f"results in {args.out}/")
    return 0


def _track(args) -> int:
    import jax

    jax.config.update("jax_enable_x64", args.dtype == "float64")
    cli_cache(args.no_cache)
    from ._jobs.tracking import TrackConfig, run_tracking

    solvers = {} if args.solvers is None else {"solvers": args.solvers}
    config = TrackConfig(
        codes=tuple(c.upper() for c in args.codes),
        paths=args.paths,
        max_steps=args.max_steps,
        frames=args.frames,
        dtype=args.dtype,
        **solvers,
    )
    results = run_tracking(
        config, args.out, show_progress=not args.no_progress, overwrite=args.overwrite
    )
    print(f"mean tracking error (mean excess over static IK), {config.frames} frames")
    rows = results["rows"]
    print(f"{'solver':>8} " + " ".join(f"{'k=' + str(k):>20}" for k in config.max_steps))
    for name in config.solvers:
        cells = []
        for k in config.max_steps:
            rs = [r for r in rows if r["solver"] == name and r["max_steps"] == k]
            mean = sum(r["mean_error"] for r in rs) / len(rs)
            excess = sum(r["mean_excess"] for r in rs) / len(rs)
            cells.append(f"{mean:>9.2e} ({excess:.2e})")
        print(f"{name:>8} " + " ".join(f"{c:>20}" for c in cells))
    if results["gif"] != "tracking.gif":
        print(results["gif"])
    print(f"results and figures in {args.out}/")
    return 0


def _preload(command: str) -> None:
    """Import what ``command`` needs (JAX, optimistix, matplotlib, viser)."""
    import importlib

    needs = {"view": ["._viewer.server", "._viewer.session"], "plot": ["._jobs.plots"]}
    for name in needs.get(command, ["._solve", "._motion", "._jobs.plots"]):
        importlib.import_module(name, __package__)


def main(argv: list[str] | None = None) -> int:
    import signal

    from ._jobs.interrupts import catching, deliver_early, held

    command = None
    with catching() as delivery:
        try:
            deliver_early()  # one that came while `python -m jaxik` loaded
            args = build_parser().parse_args(argv)
            command = args.command
            with held():  # a signal inside a library's import can crash it, or be printed
                _preload(command)
            return _run(args)
        except BaseException as exc:
            # once a signal came, whatever ends the command is that signal (raised inside
            # an extension module's import, it surfaces as an ImportError)
            if delivery.signum is None and not isinstance(exc, KeyboardInterrupt):
                raise
            delivery.stop()
            term = delivery.signum == signal.SIGTERM
            what = "viewer stopped" if command == "view" else "no results folder was written"
            print(f"jaxik: {'terminated' if term else 'interrupted'}; {what}", file=sys.stderr)
            return 143 if term else 130


def _run(args) -> int:
    try:
        if args.command == "sweep":
            return _sweep(args)
        if args.command == "plot":
            return _plot(args)
        if args.command == "animate":
            return _animate(args)
        if args.command == "track":
            return _track(args)
        if args.command == "bench":
            return _bench(args)
        if args.command == "retarget":
            return _retarget(args)
        if args.command == "view":
            return _view(args)
    except ValueError as exc:
        print(f"jaxik: error: {exc}", file=sys.stderr)
        return 2
    except RuntimeError as exc:  # a failed benchmark child: its last error line
        print(f"jaxik: error: {exc}", file=sys.stderr)
        return 1
    return 2


def entry() -> None:
    """The console script: `main`, then exit. ``import jaxik`` does not import JAX, so an
    interrupt even in a command's first second reaches `main`'s handlers (one line, 130 /
    143). After an interrupt the process ends with ``os._exit``: the results folder is
    already cleaned up, and a normal interpreter shutdown while XLA's threads are still
    busy can crash (SIGSEGV) instead of exiting with the documented code."""
    from ._jobs.interrupts import Terminated

    try:
        code = main()
    except (KeyboardInterrupt, Terminated) as exc:  # a second one, while the first was told
        code = 130 if isinstance(exc, KeyboardInterrupt) else 143
    if code in (130, 143):
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":
    entry()
