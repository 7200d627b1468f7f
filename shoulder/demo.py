"""``make demo``: the abduction study of Quental et al. (2016) on the bundled model.

Runs the unloaded frontal-plane abduction (13° to 109° in 3 s at 100 Hz) with the ideal
GH joint and with the GH joint with clearance, prints the motion's constraint residuals
and a summary of the two laws, and writes ``results/`` (tables, plots, metadata).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from shoulder.kinematics import (
    scapulothoracic_bias,
    scapulothoracic_jacobian,
    scapulothoracic_residual,
)
from shoulder.model import load_model
from shoulder.studies import abduction, write_results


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

    t0 = time.perf_counter()
    model = load_model()
    s = model.subject
    print(
        f"shoulder: DAS4 model scaled to {s.mass_kg:g} kg, {s.height_m:g} m; {len(model.muscles)} muscles in "
        f"{len(model.bundles)} bundles; loaded and calibrated in {time.perf_counter() - t0:.2f} s"
    )
    t0 = time.perf_counter()
    study = abduction(model=model, rate_hz=args.rate_hz, progress=sys.stderr.isatty())
    elapsed = time.perf_counter() - t0
    n = study.motion.n_frames
    print(f"{study.motion.source}: {n} frames, both GH laws solved in {elapsed:.1f} s ({1e3 * elapsed / n:.1f} ms per frame)")
    res = constraint_residuals(model, model.create_data(), study.motion)
    print(
        f"scapulothoracic constraint along the motion: |φ| ≤ {res['position_m'].max():.1e} m, "
        f"|J·v| ≤ {res['velocity_m_s'].max():.1e} m/s, |J·a + J̇·v| ≤ {res['acceleration_m_s2'].max():.1e} m/s²"
    )
    print(
        f"equilibrium residual: ideal ≤ {study.ideal.residual_Nm.max():.1e} N·m, clearance ≤ {study.clearance.residual_Nm.max():.1e} N·m; "
        f"Hertz iterations per frame {study.clearance.iterations.min()}-{study.clearance.iterations.max()}"
    )
    print()
    print("GH reaction (force of the glenoid on the humerus, magnitude) and the head centre's translation relative")
    print("to the glenoid centre, scapula ISB frame (clearance law: radius 25 mm, clearance 1.7 mm, K = 500 N/mm^1.5):")
    print(study.summary())
    out = write_results(study, Path(args.out), force=True, command="python -m shoulder.demo " + " ".join(argv or sys.argv[1:]))
    print()
    extras = [name for name in ("viewer.html",) if (out / name).is_file()]
    print(f"written {out}/: tables (CSV, Parquet, OpenSim .sto), gh_force.png, translation.png, muscle_forces.png, "
          f"metadata.json{''.join(', ' + e for e in extras)}")
    if extras:
        print(f"open {out / 'viewer.html'} in a browser to watch the humeral head migrate in the glenoid")
    return 0


if __name__ == "__main__":
    sys.exit(main())
