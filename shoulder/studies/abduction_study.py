"""The studies of the papers, ready to run.

:func:`abduction` is the study of Quental et al. (2016): the unloaded frontal-plane
abduction from 13° to 109° solved with the ideal GH joint and with the GH joint
with clearance, and their comparison.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from shoulder.kinematics import Motion, humerothoracic_angles_deg
from shoulder.kinematics import abduction as abduction_motion
from shoulder.loadsharing import GH, Options, Results, solve
from shoulder.model import Model, load_model


@dataclass
class AbductionStudy:
    """Both GH laws on one motion: ``ideal`` and ``clearance`` :class:`~shoulder.loadsharing.Results`."""

    model: Model
    motion: Motion
    elevation_deg: np.ndarray
    ideal: Results
    clearance: Results

    def comparison(self):
        """Per frame: elevation, GH force of both laws and their difference, the head's translation (mm)."""
        import pandas as pd

        gi, gc = self.ideal.gh_force_N["magnitude"], self.clearance.gh_force_N["magnitude"]
        fi, fc = self.ideal.forces_N, self.clearance.forces_N
        table = pd.DataFrame(
            {
                "elevation_deg": self.elevation_deg,
                "gh_force_ideal_N": gi.to_numpy(),
                "gh_force_clearance_N": gc.to_numpy(),
                "gh_force_difference_pct": 100.0 * (gc - gi).to_numpy() / gi.to_numpy(),
                "largest_bundle_force_difference_N": np.abs(fc - fi).max(axis=1),
                "total_muscle_force_ideal_N": fi.sum(axis=1),
                "total_muscle_force_clearance_N": fc.sum(axis=1),
            },
            index=self.ideal.gh_force_N.index,
        )
        return table.join(self.clearance.translation_mm.add_prefix("translation_").add_suffix("_mm"))

    def summary(self, every_deg: float = 12.0) -> str:
        """A short text table of the study, one row every ``every_deg`` of elevation."""
        c = self.comparison()
        marks = np.arange(self.elevation_deg[0], self.elevation_deg[-1] + 1e-9, every_deg)
        rows = [int(np.argmin(np.abs(self.elevation_deg - m))) for m in marks] + [len(c) - 1]
        lines = [
            f"{'elev °':>6} | {'GH ideal N':>10} {'clearance N':>11} {'Δ %':>6} | {'ant mm':>7} {'sup mm':>7} {'lat mm':>7} | {'max Δ bundle N':>14}",
        ]
        lines.append("-" * len(lines[0]))
        for k in dict.fromkeys(rows):
            r = c.iloc[k]
            lines.append(
                f"{r.elevation_deg:6.1f} | {r.gh_force_ideal_N:10.1f} {r.gh_force_clearance_N:11.1f} {r.gh_force_difference_pct:6.2f} | "
                f"{r.translation_anterior_mm:7.3f} {r.translation_superior_mm:7.3f} {r.translation_lateral_mm:7.3f} | "
                f"{r.largest_bundle_force_difference_N:14.2f}"
            )
        return "\n".join(lines)


def abduction(
    *,
    model: Model | None = None,
    start_deg: float = 13.0,
    stop_deg: float = 109.0,
    duration_s: float = 3.0,
    rate_hz: float = 100.0,
    options: Options | None = None,
    progress: bool = False,
) -> AbductionStudy:
    """The abduction study of Quental et al. (2016), with both GH laws.

    Returns
    -------
    AbductionStudy
        With ``.ideal`` and ``.clearance`` results and their ``comparison()``.
    """
    model = load_model() if model is None else model
    options = Options(progress=progress) if options is None else dataclasses.replace(options, progress=progress or options.progress)
    motion = abduction_motion(start_deg=start_deg, stop_deg=stop_deg, duration_s=duration_s, rate_hz=rate_hz, model=model)
    elevation = humerothoracic_angles_deg(model, model.create_data(), motion.q)[:, 1]
    ideal = solve(model, motion, GH.IDEAL, options)
    clearance = solve(model, motion, GH.CLEARANCE, options)
    return AbductionStudy(model=model, motion=motion, elevation_deg=elevation, ideal=ideal, clearance=clearance)


def write_results(study: AbductionStudy, folder: str | Path, *, force: bool = False, command: str = "") -> Path:
    """Write the study's results folder with :func:`shoulder.io.results_folder.write_results`.

    Tables of both laws (CSV, Parquet, OpenSim .sto), ``comparison.csv``, this study's plots
    against elevation (PNG), ``viewer.html`` and ``metadata.json``. The folder is written in a
    temporary sibling and renamed into place, so a failure never leaves a half-written folder;
    an existing folder is replaced only with ``force``.
    """
    from shoulder.io import write_results as write_folder

    parameters = {
        "study": "abduction (Quental et al. 2016)",
        "motion": study.motion.source,
        "frames": study.motion.n_frames,
        "largest_residual_Nm": {"ideal": float(study.ideal.residual_Nm.max()), "clearance": float(study.clearance.residual_Nm.max())},
    }
    return write_folder(
        folder,
        {"clearance": study.clearance, "ideal": study.ideal},  # the viewer's main scene is the clearance law
        parameters=parameters,
        command=command or None,
        extra_tables={"comparison": study.comparison()},
        force=force,
        plots=lambda where: _plots(study, where),
        viewer={"pressure": True},
    )


def _plots(study: AbductionStudy, folder: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    e = study.elevation_deg
    gi, gc = study.ideal.gh_force_N, study.clearance.gh_force_N
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for col, colour in zip(("anterior", "superior", "lateral", "magnitude"), ("C0", "C1", "C2", "k")):
        ax.plot(e, gi[col], color=colour, label=f"{col}, ideal")
        ax.plot(e, gc[col], color=colour, ls="--", label=f"{col}, clearance")
    ax.set(xlabel="humerothoracic elevation (°)", ylabel="force of the glenoid on the humerus (N)", title="GH reaction, scapula ISB frame")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(folder / "gh_force.png", dpi=120)
    plt.close(fig)

    t = study.clearance.translation_mm
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4.2))
    for col in t.columns:
        a1.plot(e, t[col], label=col)
    a1.set(xlabel="humerothoracic elevation (°)", ylabel="head-centre translation (mm)", title="GH translation (clearance law)")
    a1.legend()
    a1.grid(alpha=0.3)
    a2.plot(t["anterior"], t["superior"], "k-")
    a2.plot(t["anterior"].iloc[0], t["superior"].iloc[0], "go", label=f"{e[0]:.0f}°")
    a2.plot(t["anterior"].iloc[-1], t["superior"].iloc[-1], "rs", label=f"{e[-1]:.0f}°")
    a2.set(xlabel="anterior (mm)", ylabel="superior (mm)", title="head centre in the glenoid plane")
    a2.set_aspect("equal", adjustable="datalim")
    a2.legend()
    a2.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(folder / "translation.png", dpi=120)
    plt.close(fig)

    mi, mc = study.ideal.muscle_totals_N, study.clearance.muscle_totals_N
    top = mi.max().sort_values(ascending=False).index[:10]
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for i, m in enumerate(top):
        ax.plot(e, mi[m], color=f"C{i}", label=m)
        ax.plot(e, mc[m], color=f"C{i}", ls="--")
    ax.set(xlabel="humerothoracic elevation (°)", ylabel="muscle force (N)", title="The ten strongest muscles (solid ideal, dashed clearance)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(folder / "muscle_forces.png", dpi=120)
    plt.close(fig)
