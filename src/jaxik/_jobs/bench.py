"""``jaxik bench``: throughput, compile time and success, against optimistix, against
peer libraries and against the machine.

One child process per dtype (float32 needs x64 off, float64 on; each child gets as
many CPU devices as the machine has cores, so the driver shards every batch over them)
measures every solver on the same goals: FK of random in-limit poses with a fixed seed, for the
standard "HHH" arm alone, for a batch mixing all 27 codes, and for the Franka Panda
(its URDF, tip ``panda_hand``) with position goals ("panda-position") and full tip poses
("panda-pose"), and on request the limited humanoid (`jaxik.humanoid`, 5 effectors) with
position goals ("humanoid-position") and full effector poses ("humanoid-pose"). Success
is scored by an independent float64 NumPy FK (`numpy_fk`; for URDF problems
`peers.UrdfChain`, which composes the file's transforms joint by joint; for the humanoid
`peers.numpy_tree`), not by the solver's own error; a pose counts when both its position
(m) and angle (rad) errors are within the tolerance (every effector's, on the humanoid).
The parent runs the peers (ikpy, roboticstoolbox-python, mink; optional ``bench`` extra)
one target at a time on the same goals, reading the same URDF (mink: the humanoid's
MJCF), and merges everything into ``bench.json`` and ``throughput.png``.

Timing: ``first`` is the first call (compilation + run), ``steady`` the best of the
repeated calls after it (at least two, then until 2 s in all or 20 calls); compile_s =
first − steady. solves/s = batch / steady. A batch-1 row of a one-arm problem also times
``jk.solve`` itself, warm, one goal at a time (``latency_goals`` goals: median and p90 in
µs).

``--protocol pyroki`` or ``--protocol trac-ik`` replaces the problems with a published
benchmark's own rules (`protocols`).
"""

import json
import os
import subprocess
import sys
from dataclasses import asdict, dataclass

from .._registry import SOLVERS
from ..robots import PANDA_URDF, ZYY_URDF

SIZES = (1, 100, 10_000, 1_000_000)
QUICK_SIZES = (100, 10_000)
# jaxik's solvers under its one driver (`jaxik.SOLVERS`), and "optimistix": optimistix's
# own least_squares with its LevenbergMarquardt, vmapped (the baseline)
GENERAL = tuple(SOLVERS)
BASELINE = "optimistix"
#: Problems on a URDF chain: (file, tip link, whether goals are full tip poses).
URDF_PROBLEMS = {
    "panda-position": (PANDA_URDF, "panda_hand", False),
    "panda-pose": (PANDA_URDF, "panda_hand", True),
    "zyy": (ZYY_URDF, "tip", False),
}
#: With ``--urdf FILE --tip LINK``: the user's chain, positions and tip poses.
USER_PROBLEMS = ("urdf-position", "urdf-pose")
#: The limited humanoid, asked for by name (not in the default run: its compiles are long).
HUMANOID_PROBLEMS = ("humanoid-position", "humanoid-pose")
PROBLEMS = ("HHH", "mixed", *URDF_PROBLEMS)
PEERS = ("ikpy", "rtb", "mink")


@dataclass(frozen=True)
class BenchConfig:
    quick: bool = False
    dtypes: tuple[str, ...] = ("float32", "float64")
    problems: tuple[str, ...] = PROBLEMS
    solvers: tuple[str, ...] = GENERAL + (BASELINE,)
    sizes: tuple[int, ...] = SIZES
    peers: tuple[str, ...] = PEERS  # mink runs on humanoid-position only
    peer_goals: int = 1000
    seed: int = 0
    time_cap: float = 30.0  # skip a solver's larger batches once a call takes longer
    devices: int = 0  # CPU devices per child; 0: one per core
    urdf: str | None = None  # a user's URDF: the problems urdf-position, urdf-pose
    tip: str | None = None
    # the children run single-device programs in the calling thread
    # (jax_cpu_enable_async_dispatch=False): a one-goal `solve`'s latency halves
    inline_dispatch: bool = False
    latency_goals: int = 200  # warm `jk.solve` calls timed per batch-1 row
    # one of the field's protocols (`protocols.PROTOCOLS`) instead of the problems and
    # sizes; ``sizes`` then holds the protocol's batch sizes (or query count)
    protocol: str | None = None

    @classmethod
    def quick_config(cls) -> "BenchConfig":
        return cls(
            quick=True,
            dtypes=("float32",),
            solvers=("lm", "dls", BASELINE),
            sizes=QUICK_SIZES,
            peer_goals=200,
            time_cap=8.0,
            problems=("HHH", "mixed"),
        )

    @classmethod
    def protocol_config(cls, name: str, quick: bool = False) -> "BenchConfig":
        """A protocol's run: its batch sizes (fewer goals with ``quick``), float32,
        jaxik's default solver, roboticstoolbox beside it."""
        from .protocols import PROTOCOLS, QUICK_SIZES

        if name not in PROTOCOLS:
            raise ValueError(f"--protocol must be one of {', '.join(PROTOCOLS)}, got {name!r}")
        p = PROTOCOLS[name]
        sizes = QUICK_SIZES[name] if quick else p.sizes
        # one query at a time: one device, run in the calling thread (the latency setting)
        inline = p.one_at_a_time
        return cls(
            quick=quick, dtypes=("float32",), problems=(), solvers=("lm",), sizes=sizes,
            peers=("rtb",), peer_goals=max(sizes) if inline else min(max(sizes), 1000),
            protocol=name, devices=1 if inline else 0, inline_dispatch=inline,
        )  # fmt: skip

    def validate(self) -> None:
        bad = [d for d in self.dtypes if d not in ("float32", "float64")]
        if bad or not self.dtypes:
            raise ValueError(f"--dtypes must be float32 and/or float64, got {list(self.dtypes)}")
        from .. import _checks as checks

        for name, values in [("--dtypes", self.dtypes), ("--solvers", self.solvers),
                             ("--sizes", self.sizes), ("--problems", self.problems)]:  # fmt: skip
            checks.distinct(name, values)
        if not self.sizes or min(self.sizes) < 1:
            raise ValueError(f"--sizes must be positive integers, got {list(self.sizes)}")
        if self.protocol is not None:
            return self._validate_protocol()
        known = GENERAL + (BASELINE,)
        unknown = [s for s in self.solvers if s not in known]
        if unknown or not self.solvers:
            raise ValueError(f"unknown solver(s) {unknown}; choose from {list(known)}")
        bad = [p for p in self.peers if p not in PEERS]
        if bad:
            raise ValueError(f"unknown peer(s) {bad}; choose from {', '.join(PEERS)}")
        known = PROBLEMS + HUMANOID_PROBLEMS + (USER_PROBLEMS if self.urdf else ())
        bad = [p for p in self.problems if p not in known]
        if bad or not self.problems:
            more = "" if self.urdf else " (urdf-position, urdf-pose need --urdf FILE --tip LINK)"
            raise ValueError(
                f"--problems must be some of {', '.join(known)}{more}; got {list(self.problems)}"
            )
        if (self.urdf is None) != (self.tip is None):
            raise ValueError("--urdf FILE and --tip LINK go together")
        if self.urdf is not None:
            import jaxik as jk

            jk.Arm.from_urdf(self.urdf, tip=self.tip or "")  # a clear error now, not in a child

    def _validate_protocol(self) -> None:
        from .._registry import pose_solvers
        from .protocols import PROTOCOLS

        if self.protocol not in PROTOCOLS:
            raise ValueError(f"--protocol must be one of {', '.join(PROTOCOLS)}")
        unknown = [s for s in self.solvers if s not in pose_solvers()]
        if unknown or not self.solvers:
            raise ValueError(
                f"--protocol {self.protocol} takes full-pose solvers: {list(unknown)} are "
                f"not; choose from {list(pose_solvers())}"
            )
        bad = [p for p in self.peers if p not in ("ikpy", "rtb")]
        if bad:
            raise ValueError(f"--protocol {self.protocol}'s peers are ikpy and rtb, got {bad}")

    def urdf_problem(self, problem: str) -> tuple[str, str, bool] | None:
        """(file, tip, pose goals?) of a URDF problem, or None for a coded one."""
        if problem in URDF_PROBLEMS:
            return URDF_PROBLEMS[problem]
        if problem in USER_PROBLEMS and self.urdf and self.tip:
            return self.urdf, self.tip, problem == "urdf-pose"
        return None


def _best(rows, **match):
    rs = [r for r in rows if all(r.get(k) == v for k, v in match.items()) and "solves_per_s" in r]
    return max(rs, key=lambda r: r["batch"]) if rs else None


def _ratios(rows, peers) -> dict:
    """Speedups measured in this run, float32: every solver against the optimistix
    baseline at the largest batch both measured (mixed codes, and HHH), and the default
    "lm" against the peers (one target at a time) at its largest HHH batch. Each ratio
    records the batch and the success both reached."""
    keep = ("batch", "solves_per_s", "success_1e6")
    out: dict = {}
    for problem in ("mixed", "HHH"):
        mine = dict(dtype="float32", problem=problem)
        ratios = {}
        for solver in dict.fromkeys(r["solver"] for r in rows):
            if solver == BASELINE:
                continue
            batches = [
                b for b in {r["batch"] for r in rows}
                if _best(rows, solver=solver, batch=b, **mine)
                and _best(rows, solver=BASELINE, batch=b, **mine)
            ]  # fmt: skip
            if batches:
                ours = _best(rows, solver=solver, batch=max(batches), **mine)
                theirs = _best(rows, solver=BASELINE, batch=max(batches), **mine)
                ratios[solver] = {
                    "ratio": ours["solves_per_s"] / theirs["solves_per_s"],
                    solver: {k: ours[k] for k in keep},
                    BASELINE: {k: theirs[k] for k in keep},
                }
        if ratios:
            out["speedups_vs_optimistix" + ("" if problem == "mixed" else "_hhh")] = ratios
    for p in peers:
        problem = p.get("problem", "HHH")
        lm = _best(rows, solver="lm", dtype="float32", problem=problem)
        if lm and "solves_per_s" in p:
            suffix = "" if problem == "HHH" else f"_{problem}"
            out[f"speedup_vs_{p['peer']}{suffix}"] = {
                "ratio": lm["solves_per_s"] / p["solves_per_s"],
                "lm": {k: lm[k] for k in keep},
                p["peer"]: {k: p[k] for k in ("solves_per_s", "success_1e6")},
            }
    return out


def _start_pose(path: str, tip: str):
    """jaxik's start pose of a URDF problem's arm (`Arm.default_pose`), flat: the peers
    start there too."""
    import numpy as np

    import jaxik as jk

    arm = jk.Arm.from_urdf(path, tip=tip)
    return np.asarray(arm.to_flat(arm.default_pose()), np.float64)


def _child(config: BenchConfig, dtype: str, folder: str) -> dict:
    """One dtype's measurements, in a child process of its own (`timing`)."""
    path = os.path.join(folder, f"child-{dtype}.json")
    cmd = [sys.executable, "-m", "jaxik._jobs.timing", json.dumps(asdict(config)), dtype, path]
    proc = subprocess.run(cmd, text=True, capture_output=True)
    if proc.returncode != 0:
        tail = proc.stderr.strip().splitlines()[-1:] or ["(no output)"]
        raise RuntimeError(f"bench child for {dtype} failed: {tail[0]}")
    with open(path) as f:
        result = json.load(f)
    os.remove(path)
    return result


def _provenance(config: BenchConfig, children: dict) -> dict:
    """The run's provenance, with each dtype child's devices and dispatch mode."""
    from .results import provenance

    return provenance(config) | {
        "child_devices": {d: c["devices"] for d, c in children.items()},
        "child_async_dispatch": {d: c["async_dispatch"] for d, c in children.items()},
    }


def _run_protocol(config: BenchConfig, out: str, overwrite: bool) -> dict:
    """``--protocol``: jaxik's rows (a child per dtype) and the peers' on the same goals;
    ``bench.json`` holds the protocol's rules, the rows and the provenance."""
    from .protocols import PROTOCOLS, peer_rows
    from .results import results_folder

    protocol = PROTOCOLS[config.protocol or ""]
    with results_folder(out, "bench", overwrite) as tmp:
        children = {dtype: _child(config, dtype, tmp) for dtype in config.dtypes}
        peers = peer_rows(protocol, config.peers, config.seed, config.peer_goals, tmp)
        results = {
            "provenance": _provenance(config, children),
            "protocol": protocol.describe(),
            "rows": [r for c in children.values() for r in c["rows"]],
            "peers": peers,
        }
        with open(os.path.join(tmp, "bench.json"), "w") as f:
            json.dump(results, f, indent=1)
    return results


def run_bench(config: BenchConfig, out: str, *, overwrite: bool = False) -> dict:
    """Run the children and the peers; write ``out``/bench.json and throughput.png."""
    import numpy as np

    from .peers import UrdfChain, hhh_goals, humanoid_goals, mink_peer, urdf_peer, write_urdf
    from .plots import plot_bench
    from .results import results_folder

    config.validate()
    if config.protocol is not None:
        return _run_protocol(config, out, overwrite)
    with results_folder(out, "bench", overwrite) as tmp:
        children = {}
        for dtype in config.dtypes:
            children[dtype] = _child(config, dtype, tmp)
        peers = []
        urdf = os.path.join(tmp, "hhh.urdf")
        write_urdf(urdf)
        goals, _ = hhh_goals(config.seed, config.peer_goals)
        urdf_runs = []
        for problem in config.problems:
            spec = config.urdf_problem(problem)
            if spec is not None:
                path, tip, pose = spec
                chain = UrdfChain(path, tip)
                pruned = os.path.join(tmp, f"{problem}.urdf")  # the chain alone (`write_chain`)
                chain.write_chain(pruned)
                poses, _ = chain.goals(config.seed, config.peer_goals)
                goals_p = poses if pose else poses[:, :3, 3]
                urdf_runs.append((problem, chain, pruned, goals_p, _start_pose(path, tip)))
        for name in config.peers:
            try:
                if name == "mink":  # the humanoid's peer; arms have ikpy's and rtb's
                    if "humanoid-position" in config.problems:
                        g = humanoid_goals(config.seed, config.peer_goals, pose=False)
                        peers.append(dict(problem="humanoid-position") | mink_peer(g))
                    continue
                if "HHH" in config.problems:  # from 0.4 rad per hinge, jaxik's start
                    hhh = UrdfChain(urdf, "tip")
                    row = urdf_peer(name, hhh, urdf, goals, np.full(3, 0.4))
                    peers.append(dict(problem="HHH") | row)
                for problem, chain, pruned, g, start in urdf_runs:
                    peers.append(dict(problem=problem) | urdf_peer(name, chain, pruned, g, start))
            except ImportError as exc:
                why = f"not installed ({exc.name}); pip install -e '.[bench]'"
                peers.append(dict(peer=name, skipped=why))
        rows = [r for c in children.values() for r in c["rows"]]
        against = {}
        for dtype, c in children.items():
            for problem, per_step in c["lm_flops_per_step"].items():
                best = _best(rows, solver="lm", dtype=dtype, problem=problem)
                if best is None:
                    continue
                per_solve = per_step * best["mean_steps"]
                achieved = per_solve * best["solves_per_s"]
                against[f"{problem}/{dtype}"] = {
                    "flops_per_step": per_step,
                    "flops_per_solve": per_solve,
                    "achieved_flops_per_s": achieved,
                    "fraction_of_matmul": achieved / c["ceiling"]["matmul_flops_per_s"],
                    "fraction_of_fma_chain": achieved / c["ceiling"]["fma_chain_flops_per_s"],
                    **c["ceiling"],
                }
        results = {
            "provenance": _provenance(config, children),
            "rows": rows,
            "peers": peers,
            "against_machine": against,
            **_ratios(rows, peers),
        }
        with open(os.path.join(tmp, "bench.json"), "w") as f:
            json.dump(results, f, indent=1)
        plot_bench(results, tmp)
    return results
