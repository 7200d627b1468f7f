"""Marker-based inverse kinematics: ms per frame, and an 850-frame trial from file to results folder.

    PYTHONPATH=$PWD .venv/bin/python benchmarks/bench_ik.py [--runs 5] [--frames 850] [--no-solve]

The trial is a frontal-plane abduction to 155° and back (Ludewig rhythm, quintic time law each
way) at 100 Hz, written as a thorax-relative .trc in mm with IJ at the origin, 9 markers (IJ,
IJ_C7_mid, PX_T8_mid, AC, AA, TS, AI, EL, EM: midpoints, no forearm) and 1 mm noise.

* ``ik_ms_per_frame``: the frame loop of :func:`shoulder.kinematics.ik.solve_ik` (Gauss-Newton/KKT steps,
  warm-started, and the clavicle's held axial rotation) divided by the frames (target 0.5 ms);
* ``ik_total_s``: all of ``solve_ik`` (gaps, thorax fit, holds, the loop, residuals, filter, Motion);
* ``file_to_results_s``: ``shoulder solve trial.trc --markers map.toml --gh clearance --out DIR``
  as the command line runs it in this process (target 2 s), model loading excluded.

Each figure is the median of ``--runs`` runs (min and max beside it). The machine is shared:
the load average is printed with the figures.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

import shoulder
from shoulder.io import motion_files as io
from shoulder.kinematics.motion import ANGLE_NAMES, motion_from_angles
from shoulder.kinematics.rhythm import girdle_rhythm, quintic_time_law
from shoulder.model.markers import marker_positions

NINE = ("IJ", "IJ_C7_mid", "PX_T8_mid", "AC", "AA", "TS", "AI", "EL", "EM")
LABELS = ("IJ", "CentIJC7", "CentPXT8", "AC", "AA", "TS", "AI", "EL", "EM")


def up_and_down(model, frames: int, rate_hz: float = 100.0, start_deg: float = 10.0, stop_deg: float = 155.0):
    """Abduction from start_deg to stop_deg and back, ``frames`` frames at rate_hz."""
    t = np.arange(frames) / rate_hz
    half = t[-1] / 2.0
    s = np.where(t <= half, quintic_time_law(np.minimum(t, half), half)[0], 1.0 - quintic_time_law(np.maximum(t - half, 0.0), half)[0])
    e = np.deg2rad(start_deg + (stop_deg - start_deg) * s)
    angles = np.zeros((frames, len(ANGLE_NAMES)))
    angles[:, :6] = girdle_rhythm(e)[0]
    angles[:, 7] = -e
    angles[:, 10] = np.pi / 2
    return motion_from_angles(model, t, angles, source="benchmark", check_ranges=False)


def write_trial(model, folder: Path, frames: int) -> tuple[Path, Path]:
    motion = up_and_down(model, frames)
    P = marker_positions(model, motion.q, NINE)
    A = np.asarray(model.isb_frames["thorax"].rotation)
    o = model.landmarks["IJ"].position
    rng = np.random.default_rng(1)
    pos = {lab: (P[n] - o) @ A + rng.normal(0.0, 1e-3, P[n].shape) for lab, n in zip(LABELS, NINE)}
    pos["IJ"][:] = 0.0
    trc = folder / "trial.trc"
    io.write_markers(trc, pos, motion.t)
    toml = folder / "map.toml"
    toml.write_text("[markers]\n" + "".join(f'{lab} = "{n}"\n' for lab, n in zip(LABELS, NINE)))
    return trc, toml


def stats(samples):
    return {"median": statistics.median(samples), "min": min(samples), "max": max(samples), "n": len(samples)}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=5)
    p.add_argument("--frames", type=int, default=850)
    p.add_argument("--no-solve", action="store_true", help="skip the file-to-results run (load sharing)")
    p.add_argument("--method", choices=("sequential", "batch"), default="sequential", help="solve_ik's method (default sequential)")
    args = p.parse_args(argv)
    from shoulder.cli import main as cli
    from shoulder.kinematics import ik

    hold = {"elbow_flexion": 0.0, "forearm_pronation": np.pi / 2, "clavicle_axial_rotation": "rhythm"}
    model = shoulder.load_model()
    loop, loop_cpu, total, pipeline = [], [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        trc, toml = write_trial(model, Path(tmp), args.frames)
        markers = io.read_marker_file(trc)
        from shoulder.kinematics.marker_map import read_marker_map

        mm = read_marker_map(toml, model)
        original = ik._solve_frames

        def timed(*a, **k):
            t0, c0 = time.perf_counter(), time.process_time()
            out = original(*a, **k)
            loop.append(1e3 * (time.perf_counter() - t0) / args.frames)
            loop_cpu.append(1e3 * (time.process_time() - c0) / args.frames)
            return out

        ik._solve_frames = timed
        try:
            for _ in range(args.runs):
                t0 = time.perf_counter()
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    result = ik.solve_ik(model, markers, mm, hold=hold, method=args.method)
                total.append(time.perf_counter() - t0)
        finally:
            ik._solve_frames = original
        print(f"trial: {args.frames} frames, RMS residual {result.rms_mm():.2f} mm, "
              f"{result.iterations.mean():.2f} Gauss-Newton iterations per frame, max |phi| {result.constraint_m.max():.1e} m")  # fmt: skip
        if not args.no_solve:
            import contextlib
            import io as _io

            for k in range(args.runs):
                t0 = time.perf_counter()
                with contextlib.redirect_stdout(_io.StringIO()), contextlib.redirect_stderr(_io.StringIO()):
                    code = cli(["solve", str(trc), "--markers", str(toml), "--hold", "elbow_flexion=0", "--gh", "clearance", "--ik-method", args.method,
                                "--out", str(Path(tmp) / f"out{k}"), "--no-progress"])  # fmt: skip
                pipeline.append(time.perf_counter() - t0)
                assert code == 0
    load = os.getloadavg()
    print(f"method {args.method}")
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} cores")
    s = stats(loop)
    print(f"ik_ms_per_frame   median {s['median']:.3f} (min {s['min']:.3f}, max {s['max']:.3f})  target 0.5 ms")
    s = stats(loop_cpu)
    print(f"ik_cpu_ms_per_frame median {s['median']:.3f} (min {s['min']:.3f}, max {s['max']:.3f})  (process time: less sensitive to the load)")
    s = stats(total)
    print(f"ik_total_s        median {s['median']:.3f} (min {s['min']:.3f}, max {s['max']:.3f})")
    if pipeline:
        s = stats(pipeline)
        print(f"file_to_results_s median {s['median']:.2f} (min {s['min']:.2f}, max {s['max']:.2f})  target 2 s (includes load_model in the command)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
