"""The results of :func:`~shoulder.loadsharing.solve`: per-frame SI arrays, and tables with units in their names.

Results hold what the solve computed and nothing more; the analyses of a solved motion
(stability, cartilage pressure: :mod:`shoulder.analysis`), its files (:mod:`shoulder.io`)
and its viewer page (:mod:`shoulder.viewer`) are functions of a model and its results.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shoulder.joint.glenoid import GlenoidCap, stability
from shoulder.kinematics import Motion
from shoulder.loadsharing.options import GH, Options
from shoulder.loadsharing.terms import REACTION_JOINTS
from shoulder.model.model import GRAVITY_M_S2, Model


@dataclass
class Results:
    """Per-frame results of :func:`solve` (SI arrays; DataFrames with units in their names)."""

    model: Model
    motion: Motion
    gh: GH
    options: Options
    activations: np.ndarray  # (n, nb)
    forces_N: np.ndarray  # (n, nb)
    gh_force_body_N: np.ndarray  # (n, 3) force of the glenoid on the humerus, scapula body axes
    translation_body_m: np.ndarray  # (n, 3) head centre relative to the glenoid centre, scapula body axes
    thorax_forces_N: np.ndarray  # (n, 2) TS, AI normal forces
    conoid_N: np.ndarray  # (n,)
    reserves: np.ndarray  # (n, nv), zeros unless options.reserves
    residual_Nm: np.ndarray  # (n,) largest equilibrium residual
    iterations: np.ndarray  # (n,)
    qp_iterations: np.ndarray  # (n,)
    q: np.ndarray  # (n, nq) configurations with the solved GH translation
    reaction_forces_N: np.ndarray  # (n, 4, 3) SC, AC, HU, RU, proximal ISB frames
    reaction_moments_Nm: np.ndarray  # (n, 4, 3)
    rnea_residual: np.ndarray  # (n,) largest |τ| of RNEA with all solved forces, off the GH translation rows
    status: tuple = ()  # (n,) ProxSuite status of each frame's last QP
    stability_ratio: np.ndarray | None = None  # (n,) tan θ / tan α(φ) on the solve's cap (1 at the rim; 0 for no force)
    contact_point_isb_m: np.ndarray | None = None  # (n, 3) where −f meets the cap's sphere, from its centre, ISB; NaN for no force
    binding_facet: np.ndarray | None = None  # (n,) the rim cone's facet the reaction lies on, −1 for none (or stability off)

    @property
    def t(self) -> np.ndarray:
        return self.motion.t

    def _isb(self, vectors_body: np.ndarray) -> np.ndarray:
        A_s = np.asarray(self.model.isb_frames["scapula"].rotation)
        return vectors_body @ A_s  # rows: A_sᵀ v

    def _frame(self, values, columns):
        import pandas as pd

        return pd.DataFrame(values, index=pd.Index(self.t, name="time_s"), columns=list(columns))

    @property
    def translation_mm(self):
        """Head centre relative to the glenoid centre in the scapula's ISB frame, mm (anterior, superior, lateral)."""
        return self._frame(1e3 * self._isb(self.translation_body_m), ("anterior", "superior", "lateral"))

    @property
    def gh_force_N(self):
        """Force of the glenoid on the humerus in the scapula's ISB frame, N, with its magnitude."""
        f = self._isb(self.gh_force_body_N)
        return self._frame(np.column_stack([f, np.linalg.norm(f, axis=1)]), ("anterior", "superior", "lateral", "magnitude"))

    @property
    def contact(self):
        """The GH contact per frame: |d| and the penetration δ = |d| − c in mm, and the contact force in N.

        For the ideal law the head does not move: |d| and δ are reported as 0 and the force is the
        reaction's magnitude.
        """
        d = 1e3 * np.linalg.norm(self.translation_body_m, axis=1)
        if self.gh is GH.CLEARANCE:
            delta = d - 1e3 * self.options.law.clearance_m
        else:
            delta = np.zeros_like(d)
        force = np.linalg.norm(self.gh_force_body_N, axis=1)
        return self._frame(np.column_stack([d, delta, force]), ("distance_mm", "penetration_mm", "force_N"))

    @property
    def rim(self):
        """Per frame, the reaction on the solve's glenoid (``options.geometry.cap``): stability ratio, the
        contact point on the cap (mm from the sphere's centre, ISB: anterior, superior, lateral), its azimuth
        (0 anterior, 90 superior) and the rim cone's facet it binds on (−1: none)."""
        import pandas as pd

        point = 1e3 * self.contact_point_isb_m
        local = self.contact_point_isb_m @ self.options.geometry.cap.frame
        return pd.DataFrame(
            {
                "stability_ratio": self.stability_ratio,
                "contact_anterior_mm": point[:, 0], "contact_superior_mm": point[:, 1], "contact_lateral_mm": point[:, 2],
                "azimuth_deg": np.rad2deg(np.arctan2(local[:, 1], local[:, 0])),
                "binding_facet": self.binding_facet,
            },
            index=pd.Index(self.t, name="time_s"),
        )

    @property
    def solver(self):
        """Per frame: Hertz iterations, QP iterations, the last QP's status and the equilibrium residual."""
        import pandas as pd

        return pd.DataFrame(
            {
                "hertz_iterations": self.iterations,
                "qp_iterations": self.qp_iterations,
                "status": list(self.status),
                "residual_Nm": self.residual_Nm,
            },
            index=pd.Index(self.t, name="time_s"),
        )

    @property
    def gh_force_bw(self):
        """The GH force as a percentage of body weight."""
        bw = self.model.subject.mass_kg * GRAVITY_M_S2
        return 100.0 * self.gh_force_N / bw

    @property
    def muscle_forces_N(self):
        """Force of every bundle, N."""
        return self._frame(self.forces_N, self.model.bundles)

    @property
    def bundle_activations(self):
        """Activation of every bundle, in [0, 1]."""
        return self._frame(self.activations, self.model.bundles)

    @property
    def muscle_totals_N(self):
        """Force per muscle (sum of its bundles), N."""
        return self._frame(self.model.muscle_totals(self.forces_N), self.model.muscles)

    @property
    def residual(self):
        """Largest equilibrium residual per frame, N·m (N on the GH translational rows)."""
        return self._frame(self.residual_Nm[:, None], ("residual_Nm",))["residual_Nm"]

    @property
    def thorax_forces(self):
        """Normal forces of the thorax on the scapula at TS and AI, N."""
        return self._frame(self.thorax_forces_N, ("TS_N", "AI_N"))

    def joint_reaction_N(self, joint: str):
        """Force and moment of the proximal on the distal body at ``joint`` (sc, ac, hu, ru).

        Force in N and moment about the joint centre in N·m, in the proximal body's ISB frame
        (x anterior, y superior, z lateral).
        """
        k = REACTION_JOINTS.index(joint)
        values = np.column_stack([self.reaction_forces_N[:, k], self.reaction_moments_Nm[:, k]])
        return self._frame(values, ("Fx_N", "Fy_N", "Fz_N", "Mx_Nm", "My_Nm", "Mz_Nm"))

    def tables(self) -> dict:
        """Every table by name (the files of a results folder, :func:`shoulder.io.write_results`)."""
        out = {
            "translation_mm": self.translation_mm,
            "gh_force_N": self.gh_force_N,
            "muscle_forces_N": self.muscle_forces_N,
            "activations": self.bundle_activations,
            "muscle_totals_N": self.muscle_totals_N,
            "thorax_forces_N": self.thorax_forces,
            "residual_Nm": self.residual.to_frame(),
            "contact": self.contact,
            "rim": self.rim,
            "solver": self.solver,
        }
        out.update({f"reaction_{j}": self.joint_reaction_N(j) for j in REACTION_JOINTS})
        if self.options.reserves:
            out["reserves"] = self._frame(self.reserves, self.model.v_names)
        return out


def rim_state(cap: GlenoidCap, C, gh_force_isb_N, tolerance: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stability ratio (n,), contact point (n, 3) m and binding facet (n,) of GH forces (n, 3) N on a cap (ISB).

    ``C`` (facets + 1, 3) are the rim rows on a force in the ISB frame (None: no rows, every facet −1); a
    facet binds where its slack is at most ``tolerance`` |f| (the smallest slack of the facets, not the
    axis row). A zero force has ratio 0 and no contact point (NaN).
    """
    f = np.asarray(gh_force_isb_N, float)
    magnitude = np.linalg.norm(f, axis=1)
    live = magnitude > 0
    ratio, point = np.zeros(len(f)), np.full((len(f), 3), np.nan)
    facet = np.full(len(f), -1)
    if live.any():
        s = stability(cap, f[live])
        ratio[live], point[live] = s.ratio, s.contact_point_m
        if C is not None:
            slack = f[live] @ np.asarray(C)[:-1].T
            k = np.argmin(slack, axis=1)
            binds = slack[np.arange(len(k)), k] <= tolerance * magnitude[live]
            facet[np.flatnonzero(live)[binds]] = k[binds]
    return ratio, point, facet
