"""The studies of the papers, ready to run.

:func:`abduction` is the study of Quental et al. (2016): the unloaded frontal-plane
abduction from 13° to 109° solved with the ideal GH joint and with the GH joint
with clearance, and their comparison. Its results folder is written by
:func:`shoulder.io.results_folder.write_results` (``study.folder_arguments()`` gives what to pass).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from shoulder.kinematics import Motion, humerothoracic_angles_deg
from shoulder.kinematics import abduction as abduction_motion
from shoulder.loadsharing import GH, Options, Results, solve
from shoulder.model import Model
from shoulder.model import load_model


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

    def folder_arguments(self) -> dict:
        """Keyword arguments of :func:`shoulder.io.results_folder.write_results` for this study's results folder.

        Both laws (the clearance law first: the viewer's main scene), the
        ``comparison`` table and the study's parameters.
        """
        parameters = {
            "study": "abduction (Quental et al. 2016)",
            "motion": self.motion.source,
            "frames": self.motion.n_frames,
            "largest_residual_Nm": {"ideal": float(self.ideal.residual_Nm.max()), "clearance": float(self.clearance.residual_Nm.max())},
        }
        return {
            "results": {"clearance": self.clearance, "ideal": self.ideal},
            "parameters": parameters,
            "extra_tables": {"comparison": self.comparison()},
        }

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
