"""``make demo``: the abduction study of Quental et al. (2016) on the bundled model.

Runs the unloaded frontal-plane abduction (13° to 109° in 3 s at 100 Hz) with the ideal
GH joint and with the GH joint with clearance and writes ``results/`` (README.txt, tables by
law and kind, plots, viewer.html, metadata.json). It prints, in one screen, what it ran (model,
subject, motion, GH laws and options), how long each step took, the motion's constraint
residuals, a summary of the two laws and where the outputs are.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from shoulder import __version__
from shoulder.cli import viewer_page
from shoulder.model import load_model
from shoulder.io.results_folder import write_results
from shoulder.io.report import describe_outputs, run_lines, workers_used
from shoulder.kinematics.scapulothoracic import scapulothoracic_bias, scapulothoracic_jacobian, scapulothoracic_residual
from shoulder.studies.abduction_study import abduction


def constraint_residuals(model, data, motion) -> dict[str, np.ndarray]:
    """Per frame: |φ| (m), |J·v| (m/s) and |J·a + J̇·v| (m/s²), each the larger of the two contacts."""
    phi, vel, acc = (np.empty(motion.n_frames) for _ in range(3))
    for k, (q, v, a) in enumerate(zip(motion.q, motion.v, motion.a)):
        J = scapulothoracic_jacobian(model, data, q)
        phi[k] = np.abs(scapulothoracic_residual(model, data, q)).max()
        vel[k] = np.abs(J @ v).max()
        acc[k] = np.abs(J @ a + scapulothoracic_bias(model, data, q, v)).max()
    return {"position_m": phi, "velocity_m_s": vel, "acceleration_m_s2": acc}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m shoulder.demo", description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default="results", help="results folder (default: results); replaced if it exists")
    parser.add_argument("--rate-hz", type=float, default=100.0, help="sampling of the motion (default 100)")
    args = parser.parse_args(argv)

    start = t0 = time.perf_counter()
    model = load_model()
    loaded = time.perf_counter() - t0
    t0 = time.perf_counter()
    study = abduction(model=model, rate_hz=args.rate_hz, progress=sys.stderr.isatty())
    solved = time.perf_counter() - t0
    named = {"clearance": study.clearance, "ideal": study.ideal}
    n = study.motion.n_frames
    print(f"shoulder {__version__}: the abduction study of Quental et al. (2016), with both GH laws")
    print("\n".join(run_lines(named)))
    workers = workers_used(study.clearance)
    print(f"time     model loaded (with its stored calibration) in {loaded:.2f} s; both laws solved in {solved:.1f} s "
          f"({1e3 * solved / (2 * n):.2f} ms per frame and law, {workers} worker{'s' * (workers != 1)})")  # fmt: skip
    res = constraint_residuals(model, model.create_data(), study.motion)
    print(
        f"checks   scapulothoracic constraint |φ| ≤ {res['position_m'].max():.1e} m, |J·v| ≤ {res['velocity_m_s'].max():.1e} m/s, "
        f"|J·a + J̇·v| ≤ {res['acceleration_m_s2'].max():.1e} m/s²;\n         equilibrium residual ≤ "
        f"{max(study.ideal.residual_Nm.max(), study.clearance.residual_Nm.max()):.1e} N·m; "
        f"Hertz iterations per frame {study.clearance.iterations.min()}-{study.clearance.iterations.max()}"
    )
    print()
    print("GH reaction (force of the glenoid on the humerus, magnitude) and the head centre's translation")
    print("relative to the glenoid centre, scapula ISB frame (clearance law):")
    print(study.summary())
    print()
    t0 = time.perf_counter()
    command = "python -m shoulder.demo " + " ".join(sys.argv[1:] if argv is None else argv)
    out = write_results(Path(args.out), force=True, command=command, page=viewer_page(), **study.folder_arguments())
    print(f"outputs  written to {out}/ in {time.perf_counter() - t0:.1f} s (all done in {time.perf_counter() - start:.1f} s):")
    for line in describe_outputs(out):
        print(f"  {line}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
