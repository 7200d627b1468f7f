"""What inverse kinematics adds to a results folder: residuals, coordinates and a residual plot.

* ``ik_residuals_mm.csv`` (and ``.parquet``): a row per frame (indexed by ``time_s``), a column
  per mapped file label: the distance, mm, between the measured marker and the model's; empty
  where the marker is missing (interpolated samples too);
* ``ik_coordinates.mot``: the solved, filtered motion as an OpenSim coordinate file
  (:func:`shoulder.io.motion_files.write_mot`, DAS4 coordinate names, degrees);
* ``ik_angles.csv``: its thorax-relative ISB angles (:func:`shoulder.write_angles_csv`);
* ``ik_residuals.png``: each marker's residual along the trial, and their RMS (needs matplotlib).

The map, weights, filter, held coordinates and the laboratory's vertical go into the
``parameters`` of ``metadata.json`` (:meth:`shoulder.kinematics.ik.IKResult.metadata`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from shoulder.io.angle_tables import write_angles_csv
from shoulder.io.motion_files import write_mot
from shoulder.kinematics.ik import IKResult
from shoulder.model.model import Model

__all__ = ["plot_residuals", "residual_table", "write_ik_files"]


def residual_table(ik: IKResult):
    """The residuals as a pandas DataFrame (n, k), mm, indexed by ``time_s``, a column per file label."""
    import pandas as pd

    return pd.DataFrame(ik.residuals_mm, index=pd.Index(ik.t, name="time_s"), columns=list(ik.labels))


def write_ik_files(ik: IKResult, model: Model, folder: str | Path, *, plot: bool = True) -> list[str]:
    """Write ``ik_coordinates.mot``, ``ik_angles.csv`` and, with matplotlib, ``ik_residuals.png`` into ``folder``.

    Returns what was skipped (for the metadata).
    """
    folder = Path(folder)
    write_mot(folder / "ik_coordinates.mot", ik.motion, model)
    write_angles_csv(folder / "ik_angles.csv", ik.motion)
    if not plot:
        return []
    try:
        plot_residuals(ik, folder / "ik_residuals.png")
    except ImportError:
        return ["ik_residuals.png (pip install matplotlib)"]
    return []


def plot_residuals(ik: IKResult, path: str | Path) -> Path:
    """Draw each marker's residual (mm) along the trial, with the RMS over markers, into a PNG file."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    res = ik.residuals_mm
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for j, label in enumerate(ik.labels):
        ax.plot(ik.t, res[:, j], lw=1.0, label=f"{label} ({ik.model_markers[j]})")
    with np.errstate(invalid="ignore"):
        rms = np.sqrt(np.nanmean(res**2, axis=1))
    ax.plot(ik.t, rms, color="k", lw=2.0, label="RMS")
    ax.set(xlabel="time (s)", ylabel="marker residual (mm)", title=f"Inverse kinematics: RMS {ik.rms_mm():.2f} mm over {len(ik.labels)} markers")
    ax.set_ylim(bottom=0.0)
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def parse_holds(items) -> dict:
    """``NAME=DEG`` strings (the command line's ``--hold``) -> :func:`shoulder.kinematics.ik.solve_ik`'s ``hold`` (rad or ``"rhythm"``)."""
    from shoulder.kinematics.ik import HOLDABLE

    hold = {}
    for item in items:
        name, sep, value = item.partition("=")
        name, value = name.strip(), value.strip()
        if not sep or name not in HOLDABLE:
            raise ValueError(f"--hold {item!r}: write NAME=DEG with NAME one of {', '.join(HOLDABLE)}")
        if value == "rhythm" and name == "clavicle_axial_rotation":
            hold[name] = "rhythm"
            continue
        try:
            hold[name] = float(np.deg2rad(float(value)))
        except ValueError:
            raise ValueError(f"--hold {item!r}: {value!r} is not an angle in degrees") from None
    return hold


def solve_for_cli(args, model: Model) -> IKResult:
    """The command line's inverse kinematics: ``args.motion_file`` with ``args.markers``, ``--hold``, ``--cutoff-hz``."""
    import sys
    import warnings

    from shoulder.io.motion_files import solve_marker_file

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ik = solve_marker_file(args.motion_file, model, args.markers, format=args.motion_format, cutoff_hz=args.cutoff_hz,
                               hold=parse_holds(args.hold), max_gap_s=args.max_gap_s, method=args.ik_method)  # fmt: skip
    for w in caught:  # one line each, as the command line's errors are
        print(f"shoulder solve: warning: {' '.join(str(w.message).split())}", file=sys.stderr)
    worst = np.nanmax(ik.residuals_mm) if np.isfinite(ik.residuals_mm).any() else float("nan")
    print(f"inverse kinematics: {len(ik.t)} frames, {len(ik.labels)} markers, RMS residual {ik.rms_mm():.2f} mm (largest {worst:.2f} mm), "
          f"held: {', '.join(ik.held) or 'none'}")  # fmt: skip
    return ik


def results_folder_parts(ik: IKResult, model: Model):
    """(parameters, extra tables, extra files) that put the inverse kinematics into a results folder
    (:func:`shoulder.io.write_results`'s ``parameters``, ``extra_tables`` and ``extra_files``)."""

    def files(folder):
        write_ik_files(ik, model, folder, plot=False)
        plot_residuals(ik, Path(folder) / "ik_residuals.png")

    return {"inverse_kinematics": ik.metadata()}, {"ik_residuals_mm": residual_table(ik)}, files
