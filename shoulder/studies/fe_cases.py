"""The cases of the finite-element papers, run with the multibody surrogate.

* :func:`stability_cases`: the stability test of Forcades Pujol (2014), 750 N between the centres
  plus 430 N transverse, downward and backward, beside the FE's verdicts.
* :func:`t1_pressure`: the EMG-assisted GH forces of Forcades Pujol (2014) applied between the
  centres, and the cartilage pressure they give, beside the FE's 7.3 MPa at 90°.
* :func:`rotation_motion` and :func:`rotation_study`: internal and external rotation at the
  side (40° internal to 30° external; Büchler et al. 2002) for the native and the osteoarthritic
  geometry: translations, stability and the contact centroid.
* :func:`solve_with_rim_cone`: the ideal-joint load sharing with the reaction kept inside
  the glenoid's rim cone (a prototype of the optional QP constraint; see
  :func:`shoulder.joint.glenoid.rim_cone_rows`).
* :func:`experimental_shoulder`: the rig of the experimental-shoulder validation study at 90° abduction: the muscle forces
  the model predicts for its load, beside the rig's, and the GH reaction that the rig's forces
  imply along the model's lines of action.

Every figure quoted from a paper is in ``../shared/reference/README.md`` with its source.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from shoulder.joint.cartilage import (
    CartilageLayers,
    LayerLaw,
    cap_mesh,
    contact_pressure,
)
from shoulder.analysis.stability import cartilage_stability_limit
from shoulder.analysis.pressure import pressure_for_forces
from shoulder.joint.glenoid import (
    NATIVE,
    OSTEOARTHRITIC,
    GlenoidCap,
    JointGeometry,
    stability,
)
from shoulder.analysis.stability import stability_test
from shoulder.kinematics import (
    ANGLE_NAMES,
    Motion,
    girdle_rhythm,
    motion_from_angles,
    quintic_time_law,
)
from shoulder.loadsharing import GH, Options, PointForce, solve
from shoulder.model import GRAVITY_M_S2, Model
from shoulder.muscles import body_wrenches, line_coordinates

# ----------------------------------------------------------------------------------------------
# Forcades Pujol (2014): stability test and pressure at the EMG-assisted loads

T3_FE = {
    "inferior": {"stable": True, "limit_N": None, "note": "stable at 430 N; peak pressure 15.14 MPa (Forcades Pujol 2014, 4.2.1)"},
    "posterior": {"stable": False, "limit_N": 50.0, "note": "unstable at 430 N; stable at about 50 N with 6 MPa (Forcades Pujol 2014, 4.2.2)"},
}
"""Forcades Pujol (2014)'s FE verdicts of the stability test."""

T3_DIRECTIONS = {"inferior": (0.0, -1.0, 0.0), "posterior": (-1.0, 0.0, 0.0)}

T1_FORCES_N = {
    0: (131.9, 2.55, -29.1),
    30: (552.5, -2.57, 64.8),
    60: (839.3, -13.4, 88.3),
    90: (869.2, -12.1, -82.8),
    120: (635.9, -11.8, -308.1),
    150: (325.4, -9.39, -431.0),
}
"""GH force vectors of the EMG-assisted model of abduction, N, by abduction angle (Forcades Pujol 2014, A.4)."""

T2_PEAK_MPA_AT_90 = 7.3
"""Forcades Pujol (2014)'s FE peak contact pressure at 90° abduction with the EMG-assisted force between the centres."""


def stability_cases(model: Model | None = None, *, cap: GlenoidCap | None = None, layers: CartilageLayers | None = None, geometry: JointGeometry = NATIVE):
    """The stability test of Forcades Pujol (2014) on the cap, beside the FE's results (DataFrame).

    Rows: inferior and posterior at 430 N, and posterior at the FE's stable 50 N. Columns: the
    rigid sphere-in-cap verdict, rim angle, stability ratio and largest stable transverse force
    (closed form); the cartilage's verdict and limit (:func:`~shoulder.analysis.pressure.cartilage_stability_limit`)
    and the peak pressure where the cartilage carries the load (NaN where it does not: no
    pressure field exists); the FE's verdict and note.
    """
    import pandas as pd

    cap = geometry.cap if cap is None else cap
    mesh = cap_mesh(cap)
    rows = []
    for name, transverse in (("inferior", 430.0), ("posterior", 430.0), ("posterior", 50.0)):
        res = stability_test(750.0, transverse, T3_DIRECTIONS[name], cap=cap, cartilage=False)
        cartilage_limit = cartilage_stability_limit(geometry, 750.0, T3_DIRECTIONS[name], layers, mesh=mesh)
        peak = np.nan  # not carried: no pressure field
        if transverse <= cartilage_limit:
            p = contact_pressure(mesh, layers, head_radius_m=geometry.contact.head_radius_m, force_N=-res.resultant_N)
            peak = 1e-6 * p.peak_Pa
        fe_stable = T3_FE[name]["stable"] if transverse == 430.0 else True
        rows.append({
            "direction": name, "transverse_N": transverse, "stable": res.stable,
            "rim_angle_deg": float(np.rad2deg(res.rim_angle_rad)), "stability_ratio": res.ratio, "limit_N": res.limit_N,
            "cartilage_stable": bool(transverse <= cartilage_limit), "cartilage_limit_N": cartilage_limit, "peak_MPa": peak, "fe_stable": fe_stable, "fe_limit_N": T3_FE[name]["limit_N"], "fe_note": T3_FE[name]["note"],
        })  # fmt: skip
    return pd.DataFrame(rows)


def t1_pressure(geometry: JointGeometry = NATIVE, *, laws=tuple(LayerLaw), layers: CartilageLayers | None = None):
    """Peak pressure, contact area and force of the EMG-assisted loads applied between the centres (DataFrame).

    Forcades Pujol (2014, section 3.5.3) applies the magnitude of each EMG-assisted force vector along the line from the head's
    centre to the glenoid's centre: here, along the glenoid axis. One peak column per layer law.
    """
    import pandas as pd

    base = CartilageLayers() if layers is None else layers
    mesh = cap_mesh(geometry.cap)
    rows = []
    for angle, vector in T1_FORCES_N.items():
        magnitude = float(np.linalg.norm(vector))
        row = {"abduction_deg": angle, "force_N": magnitude}
        for law in laws:
            p = contact_pressure(mesh, dataclasses.replace(base, law=law), head_radius_m=geometry.contact.head_radius_m, force_N=magnitude * geometry.cap.axis)
            row[f"peak_MPa_{law.name.lower()}"] = 1e-6 * p.peak_Pa
            row[f"area_mm2_{law.name.lower()}"] = 1e6 * p.area_m2
            row[f"edge_loaded_{law.name.lower()}"] = p.edge_loaded
        row["fe_peak_MPa"] = T2_PEAK_MPA_AT_90 if angle == 90 else np.nan
        rows.append(row)
    return pd.DataFrame(rows)


# ----------------------------------------------------------------------------------------------
# Büchler et al. (2002): internal and external rotation at the side


def rotation_motion(
    model: Model,
    *,
    internal_deg: float = 40.0,
    external_deg: float = 30.0,
    elevation_deg: float = 5.0,
    duration_s: float = 2.0,
    rate_hz: float = 10.0,
    elbow_flexion_deg: float = 0.0,
    forearm_pronation_deg: float = 90.0,
) -> Motion:
    """Axial rotation of the humerus at the side, from ``internal_deg`` internal to ``external_deg`` external.

    The humerus is held at ``elevation_deg`` in the frontal plane (not 0: the ISB Y-X-Y
    decomposition of the humerus is singular at zero elevation, where its two Y rotations are
    about the same axis), the girdle follows :func:`~shoulder.kinematics.rhythm.girdle_rhythm` at that
    elevation (its linear fit extrapolated below 30°), and ``humerus_yy`` goes from
    +``internal_deg`` to −``external_deg`` (ISB: internal rotation positive) by a quintic time
    law over ``duration_s``, sampled at ``rate_hz``.
    """
    for name, value in (("internal_deg", internal_deg), ("external_deg", external_deg)):
        if not np.isfinite(value) or not -90.0 <= value <= 90.0:
            raise ValueError(f"{name}={value!r}: an axial rotation between −90° and 90°")
    if not np.isfinite(elevation_deg) or not 0.0 < elevation_deg < 180.0:
        raise ValueError(f"elevation_deg={elevation_deg!r}: must lie strictly between 0° and 180° (0° is singular for Y-X-Y)")
    n = int(round(duration_s * rate_hz)) + 1
    if n < 3:
        raise ValueError(f"duration_s={duration_s!r}, rate_hz={rate_hz!r}: at least 3 frames are needed")
    t = np.linspace(0.0, duration_s, n)
    s, ds, dds = quintic_time_law(t, duration_s)
    start, span = np.deg2rad(internal_deg), np.deg2rad(-external_deg - internal_deg)
    angles = np.zeros((n, len(ANGLE_NAMES)))
    rates, accelerations = np.zeros_like(angles), np.zeros_like(angles)
    e = np.full(n, np.deg2rad(elevation_deg))
    angles[:, :6], rates[:, :6], accelerations[:, :6] = girdle_rhythm(e)
    angles[:, ANGLE_NAMES.index("humerus_x")] = -e
    k = ANGLE_NAMES.index("humerus_yy")
    angles[:, k], rates[:, k], accelerations[:, k] = start + span * s, span * ds, span * dds
    angles[:, ANGLE_NAMES.index("elbow_flexion")] = np.deg2rad(elbow_flexion_deg)
    angles[:, ANGLE_NAMES.index("forearm_pronation")] = np.deg2rad(forearm_pronation_deg)
    source = f"shoulder.studies.fe_cases.rotation_motion(internal_deg={internal_deg}, external_deg={external_deg}, elevation_deg={elevation_deg})"
    return motion_from_angles(model, t, angles, rates, accelerations, source=source)


@dataclass
class ConeResults:
    """Ideal-joint load sharing with the reaction kept in the rim cone (:func:`solve_with_rim_cone`)."""

    motion: Motion
    cap: GlenoidCap
    activations: np.ndarray  # (n, nb)
    forces_N: np.ndarray  # (n, nb)
    gh_force_isb_N: np.ndarray  # (n, 3) force of the glenoid on the humerus, scapula ISB frame
    residual_Nm: np.ndarray  # (n,)
    model: Model

    @property
    def muscle_totals_N(self):
        import pandas as pd

        names = self.model.muscles
        idx = {m: [i for i, bm in enumerate(self.model.bundle_muscle) if bm == m] for m in names}
        return pd.DataFrame({m: self.forces_N[:, idx[m]].sum(axis=1) for m in names}, index=pd.Index(self.motion.t, name="time_s"))


def solve_with_rim_cone(model: Model, motion: Motion, cap: GlenoidCap, options: Options | None = None, *, facets: int = 16, max_ratio: float = 1.0) -> ConeResults:
    """Ideal-GH load sharing with the reaction kept inside the glenoid's polyhedral rim cone.

    ``shoulder.solve`` with ``Options(stability=True)`` on a joint of this cap (the constraint lives in
    :mod:`shoulder.loadsharing`); raises :class:`~shoulder.errors.InfeasibleFrame` where the
    muscles cannot keep the reaction on the cap. ``max_ratio`` < 1 narrows the cone (a margin).
    """
    options = Options() if options is None else options
    law = options.law
    if abs(law.head_radius_m + law.clearance_m - cap.sphere_radius_m) > 1e-12:  # (the ideal law sees only the cap's angles)
        law = dataclasses.replace(law, head_radius_m=cap.sphere_radius_m - law.clearance_m)
    joint = JointGeometry(name="given cap", contact=law, cap=cap)
    opt = dataclasses.replace(options, joint=joint, contact=None, stability=True, rim_cone_facets=facets, rim_cone_max_ratio=max_ratio)
    res = solve(model, motion, GH.IDEAL, opt)
    return ConeResults(
        motion=motion,
        cap=cap,
        activations=res.activations,
        forces_N=res.forces_N,
        gh_force_isb_N=res.gh_force_N[["anterior", "superior", "lateral"]].to_numpy(),
        residual_Nm=res.residual_Nm,
        model=model,
    )


B2_FE = {
    "native": {"internal_40_N": 31.5, "external_30_N": 31.9, "finding": "contact centred in the glenoid"},
    "osteoarthritic": {"internal_40_N": 41.2, "external_30_N": 77.4, "finding": "posterior subluxation in external rotation"},
}
"""The contact forces of Büchler et al. (2002) (tables 2-3) and findings."""


@dataclass
class RotationStudy:
    """IR/ER at the side for several joint geometries (:func:`rotation_study`)."""

    motion: Motion
    rotation_deg: np.ndarray  # (n,) humerus_yy, internal +
    geometries: tuple[JointGeometry, ...]
    clearance: dict  # name -> Results (clearance law with the geometry's contact)
    cone: dict  # name -> ConeResults (ideal law in the geometry's rim cone)

    def table(self, name: str):
        """Per frame, one geometry: clearance-law translation, force and stability; rim-cone force, stability and centroid."""
        import pandas as pd

        geometry = next(g for g in self.geometries if g.name == name)
        res = self.clearance[name]
        t = res.translation_mm.add_prefix("clearance_translation_").add_suffix("_mm")
        f = res.gh_force_N
        s_cl = stability(geometry.cap, f[["anterior", "superior", "lateral"]].to_numpy())
        cone = self.cone[name]
        s_co = stability(geometry.cap, cone.gh_force_isb_N)
        d_co = np.array([geometry.contact.displacement_for(fk) for fk in cone.gh_force_isb_N])  # inverse Hertz law
        pressure = pressure_for_forces(geometry, cone.gh_force_isb_N)
        table = pd.DataFrame(
            {
                "rotation_deg": self.rotation_deg,
                "clearance_force_N": f["magnitude"].to_numpy(),
                "clearance_stability_ratio": s_cl.ratio,
                "clearance_on_cap": s_cl.on_cap,
                "clearance_contact_azimuth_deg": np.rad2deg(s_cl.azimuth_rad),
                "cone_force_N": np.linalg.norm(cone.gh_force_isb_N, axis=1),
                "cone_stability_ratio": s_co.ratio,
                "cone_translation_anterior_mm": 1e3 * d_co[:, 0],
                "cone_translation_superior_mm": 1e3 * d_co[:, 1],
                "cone_translation_lateral_mm": 1e3 * d_co[:, 2],
                "centroid_anterior_mm": pressure["centroid_anterior_mm"].to_numpy(),
                "centroid_superior_mm": pressure["centroid_superior_mm"].to_numpy(),
                "peak_MPa": pressure["peak_MPa"].to_numpy(),
            },
            index=res.translation_mm.index,
        )
        # The same head translation in the glenoid's own frame (e_ap, e_si, n): version rotates it.
        d_glenoid = 1e-3 * res.translation_mm.to_numpy() @ geometry.cap.frame
        for i, axis in enumerate(("ap", "si", "axis")):
            table[f"clearance_translation_glenoid_{axis}_mm"] = 1e3 * d_glenoid[:, i]
        return table.join(t)


ROTATION_MAX_RATIO = 0.5
"""Stability ratio the rim-cone solution of :func:`rotation_study` keeps: a margin under which the
cartilage (:mod:`shoulder.analysis.pressure`) can still carry the reaction; at ratio 1 the reaction is on
the rim and the elastic layers cannot carry it (see :func:`~shoulder.analysis.pressure.cartilage_stability_limit`)."""


def rotation_study(model: Model, *, geometries=(NATIVE, OSTEOARTHRITIC), motion: Motion | None = None, options: Options | None = None, max_ratio: float = ROTATION_MAX_RATIO) -> RotationStudy:
    """IR/ER at the side (Büchler et al. 2002) for each geometry, with the clearance law and with the rim-cone ideal law.

    The clearance law sees only the geometry's contact (K, n, c): the isotropic sphere in
    sphere does not know where the rim is, so version changes nothing in its solution; its
    frames are then checked against the cap (stability ratio, on cap or not). The ideal law
    with the rim cone (:func:`solve_with_rim_cone`) does see the rim and version: the muscles
    must keep the reaction on that glenoid, and the pressure centroid follows from that
    reaction on the cartilage (:func:`~shoulder.analysis.pressure.pressure_for_forces`).
    """
    motion = rotation_motion(model) if motion is None else motion
    options = Options() if options is None else options
    clearance, cone = {}, {}
    for g in geometries:
        opt = dataclasses.replace(options, joint=g, contact=None)
        clearance[g.name] = solve(model, motion, GH.CLEARANCE, opt)
        cone[g.name] = solve_with_rim_cone(model, motion, g.cap, opt, max_ratio=max_ratio)
    rotation = np.rad2deg(motion.angles[:, ANGLE_NAMES.index("humerus_yy")])
    return RotationStudy(motion=motion, rotation_deg=rotation, geometries=tuple(geometries), clearance=clearance, cone=cone)


# ----------------------------------------------------------------------------------------------
# the experimental-shoulder validation study: the experimental shoulder at 90° abduction

E1_MEASURED_N = {
    "deltoid_1": 110.9,
    "deltoid_2": 112.5,
    "subscapularis": 168.1,
    "infraspinatus": 88.9,
    "supraspinatus": 67.1,
}
"""The rig's measured muscle forces at 90° abduction, N (the experimental-shoulder validation study, table 1)."""

E1_WEIGHT_N = 17.25
E1_WEIGHT_DISTANCE_M = 0.277
"""External weight and its distance from the top of the humeral head (the experimental-shoulder validation study)."""

_RIG_MUSCLES = {"deltoid": ("deltoid_1", "deltoid_2"), "subscapularis": ("subscapularis",), "infraspinatus": ("infraspinatus",), "supraspinatus": ("supraspinatus",)}


def static_pose(model: Model, *, elevation_deg: float = 90.0, plane_deg: float = 0.0, frames: int = 3) -> Motion:
    """A static pose (``frames`` frames, zero velocity and acceleration): elevation in a plane, girdle by the rhythm."""
    t = np.linspace(0.0, 0.1 * (frames - 1), frames)
    angles = np.zeros((frames, len(ANGLE_NAMES)))
    e = np.full(frames, np.deg2rad(elevation_deg))
    angles[:, :6] = girdle_rhythm(e)[0]
    angles[:, ANGLE_NAMES.index("humerus_y")] = np.deg2rad(plane_deg)
    angles[:, ANGLE_NAMES.index("humerus_x")] = -e
    angles[:, ANGLE_NAMES.index("forearm_pronation")] = np.pi / 2
    zeros = np.zeros_like(angles)
    return motion_from_angles(model, t, angles, zeros, zeros, source=f"shoulder.studies.fe_cases.static_pose(elevation_deg={elevation_deg})")


def gravity_compensation(model: Model) -> tuple[PointForce, ...]:
    """Point forces m·g upward at every body's centre of mass: with them the model weighs nothing."""
    pm = model.pin_model
    names = ("thorax", "clavicle", "scapula", "humerus", "ulna", "radius")
    loads = []
    for body, jid in zip(names, model.body_joint_ids):
        if jid == 0:
            continue
        inertia = pm.inertias[jid]
        loads.append(PointForce(body=body, point=np.array(inertia.lever), force_N=np.array([0.0, inertia.mass * GRAVITY_M_S2, 0.0])))
    return tuple(loads)


def rig_weight(model: Model, *, weight_N: float = E1_WEIGHT_N, distance_m: float = E1_WEIGHT_DISTANCE_M, head_radius_m: float = 0.025) -> PointForce:
    """The rig's weight: ``weight_N`` down, on the humerus's long axis ``distance_m`` from the top of the head.

    The top of the head is taken ``head_radius_m`` proximal to the head's centre along the
    humerus's ISB long axis (y), so the weight acts ``distance_m − head_radius_m`` distal to the centre.
    """
    A_h = np.asarray(model.isb_frames["humerus"].rotation)
    point = -(distance_m - head_radius_m) * A_h[:, 1]
    return PointForce(body="humerus", point=point, force_N=np.array([0.0, -weight_N, 0.0]))


@dataclass
class ExperimentalShoulder:
    """the experimental-shoulder validation study's rig at 90° abduction with the model (:func:`experimental_shoulder`)."""

    muscles: object  # DataFrame: predicted (rig load alone; rig load + arm weight) vs measured, per rig muscle
    rig_reaction_N: np.ndarray  # (3,) GH reaction the rig's forces imply, scapula ISB frame
    rig_moment_residual_Nm: np.ndarray  # (3,) moment about the head centre they leave unbalanced, ISB scapula frame
    predicted_reaction_N: np.ndarray  # (3,) GH reaction of the prediction (rig load alone), ISB frame
    predicted_reaction_with_arm_N: np.ndarray  # (3,) with the model's own arm weight too
    rig_stability_ratio: float
    predicted_stability_ratio: float


def experimental_shoulder(model: Model, *, cap: GlenoidCap | None = None, options: Options | None = None) -> ExperimentalShoulder:
    """The experimental shoulder of the experimental-shoulder validation study: prediction vs the rig's forces, and the rig's implied GH reaction.

    Prediction: static optimisation (ideal GH) at 90° humerothoracic abduction in the frontal
    plane with the rig's 17.25 N weight, once with the model's gravity cancelled (the rig has
    composite bones and no forearm: its weight stands for the arm) and once with it.
    Rig: each measured force is shared by the model's bundles of that muscle in proportion to
    their maximal isometric force (the two deltoid cables together over all deltoid bundles),
    and the force of the glenoid on the humerus follows from the humerus's translational
    balance with the weight (gravity cancelled). The moment they leave about the head centre
    is reported: the model's lines of action are not the rig's cables.
    """
    import pandas as pd

    cap = NATIVE.cap if cap is None else cap
    options = Options() if options is None else options
    motion = static_pose(model)
    weight = rig_weight(model)
    compensation = gravity_compensation(model)
    alone = solve(model, motion, GH.IDEAL, dataclasses.replace(options, loads=(weight, *compensation)))
    with_arm = solve(model, motion, GH.IDEAL, dataclasses.replace(options, loads=(weight,)))
    k = 1
    totals_alone, totals_arm = alone.muscle_totals_N.iloc[k], with_arm.muscle_totals_N.iloc[k]
    rows = []
    for muscle, cables in _RIG_MUSCLES.items():
        rows.append({
            "muscle": muscle, "measured_N": sum(E1_MEASURED_N[c] for c in cables),
            "predicted_rig_load_N": float(totals_alone[muscle]), "predicted_with_arm_weight_N": float(totals_arm[muscle]),
        })  # fmt: skip
    table = pd.DataFrame(rows).set_index("muscle")

    # The rig's forces along the model's lines of action.
    data = model.create_data()
    q = motion.q[k]
    _, _, W = line_coordinates(model, data, q)
    F0 = model.muscle_set.hill.max_isometric_force_N
    forces = np.zeros(len(model.bundles))
    for muscle, cables in _RIG_MUSCLES.items():
        idx = [i for i, m in enumerate(model.bundle_muscle) if m == muscle]
        forces[idx] = sum(E1_MEASURED_N[c] for c in cables) * F0[idx] / F0[idx].sum()
    wrenches = body_wrenches(W, forces)  # (nbody, 6) world, moments about the world origin
    arm = [3, 4, 5]  # humerus, ulna, radius
    f_m, m_m = wrenches[arm, :3].sum(axis=0), wrenches[arm, 3:].sum(axis=0)
    pm, pd_ = model.pin_model, data.pin_data
    pin.forwardKinematics(pm, pd_, q)
    pin.updateFramePlacements(pm, pd_)
    gh = pm.getJointId("gh")
    oMh = pd_.oMi[gh]
    p_w = oMh.act(np.asarray(weight.point, float))
    f_gh_world = -(f_m + weight.force_N)
    centre = oMh.translation
    moment = m_m + np.cross(p_w, weight.force_N) - np.cross(centre, f_m + weight.force_N)
    R_s = pd_.oMf[model.frame_id("scapula")].rotation @ np.asarray(model.isb_frames["scapula"].rotation)
    rig_reaction = R_s.T @ f_gh_world
    rig_moment = R_s.T @ moment
    pred = alone.gh_force_N.iloc[k][["anterior", "superior", "lateral"]].to_numpy(float)
    pred_arm = with_arm.gh_force_N.iloc[k][["anterior", "superior", "lateral"]].to_numpy(float)
    return ExperimentalShoulder(
        muscles=table, rig_reaction_N=rig_reaction, rig_moment_residual_Nm=rig_moment,
        predicted_reaction_N=pred, predicted_reaction_with_arm_N=pred_arm,
        rig_stability_ratio=float(stability(cap, rig_reaction).ratio[0]), predicted_stability_ratio=float(stability(cap, pred).ratio[0]),
    )  # fmt: skip


__all__ = [
    "T1_FORCES_N", "T2_PEAK_MPA_AT_90", "T3_FE", "B2_FE", "E1_MEASURED_N", "E1_WEIGHT_N", "E1_WEIGHT_DISTANCE_M",
    "stability_cases", "t1_pressure", "rotation_motion", "rotation_study", "RotationStudy", "solve_with_rim_cone",
    "ConeResults", "static_pose", "gravity_compensation", "rig_weight", "experimental_shoulder", "ExperimentalShoulder",
]  # fmt: skip
