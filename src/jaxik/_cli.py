"""The ``jaxik`` command line: ``sweep`` (the main job) and ``plot``.

Errors in the user's input end with a one-line message and exit status 2, never a
traceback.
"""

import argparse
import os
import sys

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
    sw.add_argument(
        "--max-steps",
        type=_positive_int,
        default=None,
        help="step budget of every solver (default: each solver's own)",
    )
    sw.add_argument("--out", default=DEFAULT_OUT, help=f"results folder (default {DEFAULT_OUT})")
    sw.add_argument("--full", action="store_true", help="a large run: 10,000 goals per code")
    sw.add_argument("--no-progress", action="store_true")

    pl = sub.add_parser("plot", help="remake the figures of a results folder")
    pl.add_argument("folder")
    return parser


def _sweep(args) -> int:
    import jax

    jax.config.update("jax_enable_x64", args.dtype == "float64")
    from ._sweep import SweepConfig, run_sweep

    targets = args.targets or (10_000 if args.full else 20)
    unreachable = args.unreachable if args.unreachable is not None else (1000 if args.full else 5)
    kwargs = {}
    if args.solvers is not None:
        kwargs["solvers"] = args.solvers
    if args.codes is not None:
        kwargs["codes"] = tuple(c.upper() for c in args.codes)
    config = SweepConfig(
        targets=targets,
        unreachable=unreachable,
        seed=args.seed,
        dtype=args.dtype,
        max_steps=args.max_steps,
        **kwargs,
    )
    results = run_sweep(config, args.out, show_progress=not args.no_progress)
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
        worst_text = f"{worst['code']} {worst['success_1e-6']:.2f}"
        print(
            f"{s:>8} {s6:>10.4f} {s3:>10.4f} {worst_text:>16} "
            f"{med:>9.0f} {t['solves_per_s']:>10.0f} {t['compile_s']:>9.1f} {t['compilations']:>8}"
        )
    print(f"results and figures in {out}/")


def _plot(args) -> int:
    from ._plots import plot_results

    paths = plot_results(args.folder)
    print("\n".join(paths))
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.command == "sweep":
            return _sweep(args)
        if args.command == "plot":
            return _plot(args)
    except ValueError as exc:
        print(f"jaxik: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("jaxik: interrupted; no results folder was written", file=sys.stderr)
        return 130
    return 2


if __name__ == "__main__":
    sys.exit(main())
