"""Benchmarks of the foundation: import, model loading and the default abduction.

Run with ``make bench``. These machines are noisy, so each figure is the median of
repeated runs, with the spread (min to max) beside it, and the ratio to its target.
Results are printed and written to ``benchmarks/results/latest.json``.

Targets: ``import shoulder`` under 0.5 s; ``load_model()`` under 0.2 s; the default
abduction (3 s at 100 Hz, 301 frames) with its projection onto the scapulothoracic
constraint under 0.2 ms per frame (issue 2); lengths and R of the 69 bundles at one pose
under 100 µs, the Delft set under 250 µs (issue 3); load sharing per frame of the default
abduction, ideal GH under 0.3 ms and clearance under 0.6 ms, peak memory under 300 MB
(issue 4); stability and pressure add under 20 % to a 100-frame clearance solve (issue 6). The
script exits 1 when a target is missed.
"""

from __future__ import annotations

import json
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def _stats(samples: list[float]) -> dict:
    return {"median": statistics.median(samples), "min": min(samples), "max": max(samples), "n": len(samples)}


def bench_import(repeats: int = 9) -> dict:
    """Wall time of a fresh interpreter running ``import shoulder``, minus that of ``pass``."""

    def run(code: str) -> float:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], check=True)
        return time.perf_counter() - t0

    base = [run("pass") for _ in range(repeats)]
    full = [run("import shoulder") for _ in range(repeats)]
    return {"import_s": _stats([f - statistics.median(base) for f in full]), "interpreter_s": _stats(base)}


def bench_calls(fn, repeats: int) -> dict:
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t0)
    return _stats(samples)


def bench_muscles(repeats: int = 3) -> dict:
    """Lengths and R of every bundle at one pose, over the poses of the default abduction (warm workspace)."""
    import shoulder
    from shoulder.muscles import lengths_and_jacobian

    out = {}
    for name in ("quental", "delft"):
        model = shoulder.load_model(muscles=name)
        data = model.create_data()
        motion = shoulder.abduction(model=model)
        samples = []
        for _ in range(repeats):
            for q in motion.q:
                t0 = time.perf_counter()
                lengths_and_jacobian(model, data, q)
                samples.append(time.perf_counter() - t0)
        out[f"paths_{name}_s"] = _stats(samples)
    return out


def _per_frame_times(model, motion, repeats: int) -> dict:
    """Median seconds per frame of both GH laws, with every core and in one process, alternated so that both
    see the same spells of a noisy machine; and the mean iteration counts."""
    import numpy as np

    from shoulder import loadsharing as ls

    n, serial, out = motion.n_frames, ls.Options(workers=1), {}
    for gh in (ls.GH.IDEAL, ls.GH.CLEARANCE):
        samples = {"": [], "_1_worker": []}
        for _ in range(repeats):
            for suffix, options in (("", None), ("_1_worker", serial)):
                t0 = time.perf_counter()
                res = ls.solve(model, motion, gh, options)
                samples[suffix].append((time.perf_counter() - t0) / n)
        for suffix, values in samples.items():
            out[f"{gh.value}_per_frame{suffix}_s"] = _stats(values)
        out[f"{gh.value}_mean_hertz_iterations"] = float(np.mean(res.iterations))
        out[f"{gh.value}_mean_qp_iterations"] = float(np.mean(res.qp_iterations))
    return out


def _block_split(model, motion, repeats: int) -> dict:
    """Where a frame's time goes, in one-process solves of both laws: each block's functions wrapped with a timer."""
    import functools

    from proxsuite import proxqp

    from shoulder import loadsharing as ls

    n, serial, out = motion.n_frames, ls.Options(workers=1), {}
    acc: dict[str, float] = {}
    nested: list[float] = []  # time of the timed calls inside each running timed call

    def timed(owner, name, block):
        """``owner.name`` wrapped to add its own time to ``block``: exclusive of the timed calls it makes."""
        fn = getattr(owner, name)

        @functools.wraps(fn)
        def inner(*args, **kwargs):
            nested.append(0.0)
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                elapsed = time.perf_counter() - t0
                acc[block] = acc.get(block, 0.0) + elapsed - nested.pop()
                if nested:
                    nested[-1] += elapsed

        return fn, inner

    dense = proxqp.dense.QP

    class TimedQP:  # ProxSuite's init, update and solve, timed
        def __init__(self, *args):
            self._qp = dense(*args)

        def __getattr__(self, name):
            attr = getattr(self._qp, name)
            if name not in ("init", "update", "solve"):
                return attr
            return timed(self._qp, name, "QP solve (ProxSuite)")[1]

    import pinocchio as pin

    from shoulder.loadsharing import ideal as ls_ideal
    from shoulder.loadsharing import study as ls_study
    from shoulder.loadsharing import terms as ls_terms

    wrapped = [
        (pin, "computeJointJacobians", "kinematics (Pinocchio)"),
        (pin, "forwardKinematics", "kinematics (Pinocchio)"),
        (pin, "rnea", "RNEA (Pinocchio)"),
        # (each where load sharing looks it up)
        (ls_terms, "lengths_jacobian_and_lines", "paths and R"),
        (ls_ideal, "lengths_jacobian_and_lines", "paths and R"),
        (ls_terms, "force_parts", "Hill forces"),
        (ls_ideal, "force_parts", "Hill forces"),
        (ls_study, "constraint_rows", "constraint rows"),
        (ls_terms, "constraint_rows", "constraint rows"),
        (ls.StaticOptimisation, "assemble", "QP build"),
        (ls.StaticOptimisation, "set_muscles", "QP build"),
        (ls.StaticOptimisation, "set_gh_block", "QP build"),
        (ls.StaticOptimisation, "set_frame", "QP build"),
        (ls.StaticOptimisation, "matrices", "QP build"),
        (ls_study, "reactions", "joint reactions"),
    ]
    originals = []
    try:
        for owner, name, block in wrapped:
            fn, inner = timed(owner, name, block)
            originals.append((owner, name, fn))
            setattr(owner, name, inner)
        proxqp.dense.QP = TimedQP
        for gh in (ls.GH.IDEAL, ls.GH.CLEARANCE):
            runs = []
            for _ in range(repeats):
                acc.clear()
                t0 = time.perf_counter()
                ls.solve(model, motion, gh, serial)  # (a forked worker's timers would stay in the worker)
                total = time.perf_counter() - t0
                split = {k: v / n for k, v in acc.items()}
                # Each block's time excludes the other timed blocks it calls (the paths' Pinocchio kinematics).
                split["other (checks, bookkeeping, results)"] = total / n - sum(split.values())
                runs.append(split)
            blocks = sorted({k for r in runs for k in r}, key=lambda k: k.startswith("other"))
            out[f"{gh.value}_blocks_s"] = {k: statistics.median(r.get(k, 0.0) for r in runs) for k in blocks}
    finally:
        proxqp.dense.QP = dense
        for owner, name, fn in originals:
            setattr(owner, name, fn)
    return out


def bench_load_sharing(model, repeats: int = 5) -> dict:
    """Both GH laws on the default abduction: median ms per frame, and where a frame's time goes.

    The default solve uses every core (``Options.workers``: forked workers, one per group of
    segments); the same solve in one process is timed beside it. The split is measured inside real
    one-process solves: the functions of each block are wrapped with a timer for a second series of
    runs (the timers add about 1 µs per call, so the totals are taken from the unwrapped runs).
    "other" is the rest of the frame loop: checks, bookkeeping, results.
    """
    import shoulder
    from shoulder import loadsharing as ls
    from shoulder.loadsharing.parallel import worker_count

    motion = shoulder.abduction(model=model)
    n = motion.n_frames
    serial = ls.Options(workers=1)
    out = {"workers": worker_count(ls.Options(), len(ls.segments(n))), "segments": len(ls.segments(n))}
    out.update(_per_frame_times(model, motion, repeats))
    out.update(_block_split(model, motion, repeats))
    import resource

    out["peak_rss_MB"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    # The largest child process: a forked load-sharing worker (or an interpreter of the import timing).
    # Its pages are mostly shared with this process, so the sum of the two overstates the total.
    out["peak_rss_child_MB"] = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    return out


def bench_stability_pressure(model, frames: int = 100) -> dict:
    """Stability and contact pressure of a 100-frame clearance study, as a fraction of its solve time."""
    import shoulder
    from shoulder import loadsharing as ls
    from shoulder.analysis.pressure import pressure_for_results
    from shoulder.analysis.stability import stability_for_results

    motion = shoulder.abduction(model=model, duration_s=3.0, rate_hz=(frames - 1) / 3.0)
    t0 = time.perf_counter()
    res = ls.solve(model, motion, ls.GH.CLEARANCE)
    t_solve = time.perf_counter() - t0
    samples = []
    for _ in range(3):
        t0 = time.perf_counter()
        stability_for_results(model, res)
        pressure_for_results(model, res)
        samples.append(time.perf_counter() - t0)
    extra = statistics.median(samples)
    return {"stability_pressure_s": extra, "clearance_100_frames_s": t_solve, "stability_pressure_fraction": extra / t_solve}


def main() -> int:
    import shoulder

    results = {"python": platform.python_version(), "machine": platform.machine(), "processor": platform.processor()}
    results.update(bench_import())
    results["load_model_s"] = bench_calls(shoulder.load_model, 30)
    model = shoulder.load_model()
    motion = shoulder.abduction(model=model)
    frames = motion.n_frames
    stats = bench_calls(lambda: shoulder.abduction(model=model), 30)
    results["abduction_s"] = stats
    results["abduction_ms_per_frame"] = {k: (1e3 * v / frames if k != "n" else v) for k, v in stats.items()}
    results["frames"] = frames

    results.update(bench_muscles())
    results.update(bench_load_sharing(model))
    results.update(bench_stability_pressure(model))
    w = f"{results['workers']} worker{'s' if results['workers'] > 1 else ''}"

    targets = [
        ("import shoulder", results["import_s"]["median"], 0.5, "s"),
        ("load_model()", results["load_model_s"]["median"], 0.2, "s"),
        ("abduction, per frame", results["abduction_ms_per_frame"]["median"] / 1e3, 0.2e-3, "s"),
        ("paths+R, 69 bundles", results["paths_quental_s"]["median"], 100e-6, "s"),
        ("paths+R, Delft 138", results["paths_delft_s"]["median"], 250e-6, "s"),
        (f"ideal GH, per frame ({w})", results["ideal_per_frame_s"]["median"], 0.3e-3, "s"),
        (f"clearance GH, per frame ({w})", results["clearance_per_frame_s"]["median"], 0.6e-3, "s"),
        ("stability+pressure / solve", results["stability_pressure_fraction"], 0.20, ""),
        # (an upper bound: a forked child's resident pages include those it shares with this process)
        ("peak memory + largest child (MB)", results["peak_rss_MB"] + results["peak_rss_child_MB"], 300, ""),
    ]
    print(f"{'what':<34} {'median':>12} {'target':>10} {'ratio':>7}")
    for what, value, target, unit in targets:
        print(f"{what:<34} {value:>10.4g} {unit:1} {target:>8.3g} {unit:1} {value / target:>7.3f}")
    for gh in ("ideal", "clearance"):
        one = results[f"{gh}_per_frame_1_worker_s"]["median"]
        print(f"{gh} GH in one process: {1e3 * one:.3f} ms per frame ({one / results[f'{gh}_per_frame_s']['median']:.2f}x the time "
              f"with {w}, {results['segments']} segments); median time per frame of each block (mean Hertz iterations "
              f"{results[f'{gh}_mean_hertz_iterations']:.2f}):")
        for block, value in results[f"{gh}_blocks_s"].items():
            print(f"  {block:<44} {1e6 * value:8.0f} µs")
    print(f"peak resident memory {results['peak_rss_MB']:.0f} MB, of the largest child process {results['peak_rss_child_MB']:.0f} MB")
    results["targets"] = [{"what": w, "median": v, "target": t, "ratio": v / t} for w, v, t, _ in targets]
    out = HERE / "results" / "latest.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps(results, indent=2) + "\n")
    print(f"written {out.relative_to(HERE.parent)}")
    return 0 if all(v <= t for _, v, t, _ in targets) else 1


if __name__ == "__main__":
    sys.exit(main())
