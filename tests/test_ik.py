"""Marker-based inverse kinematics: synthetic trials made from the model give its coordinates back.

A trial is generated from known coordinates: the model's markers are placed by Pinocchio along a
motion, moved into a laboratory frame (rotated, shifted, Y- or Z-up) or left thorax-relative, and
given noise and gaps. The IK must return the coordinates (scapula within 2°, humerus within 1°,
as rotation angles between the true and the solved segment), hold the scapula on the thorax to
1e-9 m, and leave residuals of the size of the noise. Without noise it must return them exactly.
"""

from __future__ import annotations

import warnings

import numpy as np
import pinocchio as pin
import pytest

import shoulder
from shoulder.errors import MarkerMapError, MotionError, UndeterminedCoordinateWarning
from shoulder.io import motion_files as io
from shoulder.kinematics.ik import HOLDABLE, fit_thorax, missing_samples, solve_ik
from shoulder.kinematics.marker_map import MarkerMap, read_marker_map
from shoulder.kinematics.motion import ANGLE_NAMES, motion_from_angles
from shoulder.kinematics.rhythm import girdle_rhythm, quintic_time_law
from shoulder.kinematics.scapulothoracic import scapulothoracic_residual
from shoulder.model.markers import (
    MarkerTerms,
    marker_positions,
    model_markers,
    with_markers,
)

NINE = ("IJ", "IJ_C7_mid", "PX_T8_mid", "AC", "AA", "TS", "AI", "EL", "EM")
"""A 9-marker set: thorax midpoints, no forearm."""

HELD = {"elbow_flexion": 0.0, "forearm_pronation": np.pi / 2, "clavicle_axial_rotation": "rhythm"}


def elevation_motion(model, stop_deg=120.0, *, start_deg=15.0, plane_deg=20.0, axial_deg=10.0, rate_hz=100.0, duration_s=2.0,
                     elbow=None, pronation=None):  # fmt: skip
    """Elevation by the Ludewig rhythm, without the joint-range check (so it may pass 120°)."""
    n = int(round(duration_s * rate_hz)) + 1
    t = np.linspace(0.0, duration_s, n)
    s = quintic_time_law(t, duration_s)[0]
    e = np.deg2rad(start_deg + (stop_deg - start_deg) * s)
    angles = np.zeros((n, len(ANGLE_NAMES)))
    angles[:, :6] = girdle_rhythm(e)[0]
    angles[:, 6], angles[:, 7], angles[:, 8] = np.deg2rad(plane_deg), -e, np.deg2rad(axial_deg)
    angles[:, 9] = 0.0 if elbow is None else elbow(t)
    angles[:, 10] = np.pi / 2 if pronation is None else pronation(t)
    return motion_from_angles(model, t, angles, source="synthetic", check_ranges=False)


def lab_frame(up="z", angle=0.6, shift=(0.3, 1.2, 0.9)):
    """A rotation and shift from the thorax frame (y up) to a laboratory frame with ``up`` vertical."""
    c, s = np.cos(angle), np.sin(angle)
    turn = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])  # about the vertical
    to_lab = {"y": np.eye(3), "z": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])}[up]
    return to_lab @ turn, np.asarray(shift)


def trial(model, motion, names=NINE, *, noise_m=0.0, R=np.eye(3), o=np.zeros(3), seed=1, labels=None):
    """Marker trajectories (a shoulder.io.motion_files.Markers) of ``names`` along ``motion``."""
    rng = np.random.default_rng(seed)
    P = marker_positions(model, motion.q, names)
    labels = labels or [n.lower() for n in names]
    pos = {lab: P[n] @ R.T + o + rng.normal(0.0, noise_m, P[n].shape) for lab, n in zip(labels, names)}
    rate = 1.0 / float(np.mean(np.diff(motion.t)))
    return io.Markers(t=motion.t, positions_m=pos, rate_hz=rate, source="synthetic trial")


def mapping(model, names=NINE, labels=None, **extra):
    labels = labels or [n.lower() for n in names]
    return MarkerMap.from_dict({"markers": dict(zip(labels, names)), **extra}, model)


def rotation_errors_deg(model, q_true, q):
    """Largest and RMS angle (deg) between the true and the solved rotation of clavicle, scapula and humerus."""
    pm = model.pin_model
    a, b = pm.createData(), pm.createData()
    err = {body: [] for body in ("clavicle", "scapula", "humerus")}
    ids = {body: pm.getJointId(j) for body, j in zip(err, ("sc", "ac", "gh"))}
    for qa, qb in zip(q_true, q):
        pin.forwardKinematics(pm, a, qa)
        pin.forwardKinematics(pm, b, qb)
        for body, j in ids.items():
            err[body].append(np.rad2deg(np.linalg.norm(pin.log3(a.oMi[j].rotation.T @ b.oMi[j].rotation))))
    return {body: (max(v), float(np.sqrt(np.mean(np.square(v))))) for body, v in err.items()}


@pytest.fixture(scope="module")
def raise120(model):
    return elevation_motion(model, 120.0)


# ----------------------------------------------------------------------------------------------
# Model markers


def test_markers_are_the_landmarks_and_their_means(model, raise120):
    P = marker_positions(model, raise120.q)
    frames = io.landmark_trajectories(model, raise120)
    assert max(np.abs(P[k] - frames[k]).max() for k in frames) < 1e-15
    for name, (a, b) in {"IJ_C7_mid": ("IJ", "C7"), "PX_T8_mid": ("PX", "T8"), "EL_EM_mid": ("EL", "EM"), "RS_US_mid": ("RS", "US")}.items():
        np.testing.assert_allclose(P[name], 0.5 * (P[a] + P[b]), atol=1e-15)
    assert model_markers(model)["RS_US_mid"].bodies == ("radius", "ulna")
    # RS and US sit where DAS4 puts them: 2-3 cm apart at the wrist, about 25 cm below the elbow
    wrist = np.linalg.norm(P["RS"] - P["US"], axis=1)
    assert np.all((wrist > 0.02) & (wrist < 0.08))


def test_marker_jacobian_matches_finite_differences(model, raise120):
    user = with_markers(model, {"CLUSTER1": ("humerus", (0.02, -0.12, 0.03)), "CLAV": ("clavicle", (0.0, 0.01, 0.1))})
    names = tuple(model_markers(user))
    terms = MarkerTerms(user, names)
    pm = model.pin_model
    pd = pm.createData()
    q = raise120.q[150].copy()
    q[model.joints["hu"].idx_q] = 0.8
    pin.computeJointJacobians(pm, pd, q)
    J = terms.jacobian(pd)
    fd = np.empty_like(J)
    for i in range(pm.nv):
        dv = np.zeros(pm.nv)
        dv[i] = 1e-7
        pin.forwardKinematics(pm, pd, pin.integrate(pm, q, dv))
        plus = terms.positions(pd)
        pin.forwardKinematics(pm, pd, pin.integrate(pm, q, -dv))
        fd[:, :, i] = (plus - terms.positions(pd)) / 2e-7
    assert np.abs(J - fd).max() < 1e-8


def test_user_markers_scale_with_the_subject():
    small = shoulder.load_model(height_m=1.60, muscles=None)
    tall = shoulder.load_model(height_m=1.95, muscles=None)
    spec = {"CL1": ("humerus", (0.02, -0.12, 0.03))}
    a, b = with_markers(small, spec).markers["CL1"].position, with_markers(tall, spec).markers["CL1"].position
    np.testing.assert_allclose(b / a, 1.95 / 1.60, rtol=1e-12)
    np.testing.assert_allclose(with_markers(small, spec, scale=False).markers["CL1"].position, spec["CL1"][1])


@pytest.mark.parametrize(
    "spec, match",
    [({"X": ("femur", (0, 0, 0))}, "unknown body 'femur'"), ({"X": ("humerus", (0, 0))}, "three finite numbers"),
     ({"AA": ("scapula", (0, 0, 0))}, "built-in"), ({"X": "humerus"}, "give \\(body")],
)  # fmt: skip
def test_bad_user_markers(model, spec, match):
    with pytest.raises(ValueError, match=match):
        with_markers(model, spec)


# ----------------------------------------------------------------------------------------------
# Marker maps


def test_marker_map_file(tmp_path, model):
    path = tmp_path / "map.toml"
    path.write_text('up = "Z"\n[markers]\nij = "IJ"\ncentijc7 = "IJ_C7_mid"\naa = "AA"\n[weights]\naa = 2.0\n')
    mm = read_marker_map(path, model)
    assert mm.markers == {"ij": "IJ", "centijc7": "IJ_C7_mid", "aa": "AA"}
    assert mm.weights == {"ij": 1.0, "centijc7": 1.0, "aa": 2.0}
    assert mm.up == "z" and mm.source == str(path)


@pytest.mark.parametrize(
    "text, match",
    [
        ('[markers]\naa = "AB"\n', "label 'aa' maps to 'AB', which is not a model marker"),
        ('[markers]\naa = "AA"\n[weights]\nts = 1.0\n', "names label 'ts'"),
        ('[markers]\naa = "AA"\n[weights]\naa = -1\n', "aa = -1: a weight must be a positive number"),
        ('[markers]\naa = "AA"\nbb = "AA"\n', "'aa' and 'bb' both map to model marker 'AA'"),
        ('up = "w"\n[markers]\naa = "AA"\n', "up = 'w'"),
        ('[weights]\naa = 1\n', "no \\[markers\\] table"),
        ('[markers]\naa = 3\n', "aa = 3"),
        ('[markers\n', "not valid TOML"),
        ('[marker]\naa = "AA"\n', "unknown key"),
    ],
)
def test_bad_marker_maps_name_the_file_and_label(tmp_path, model, text, match):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(MarkerMapError, match=match) as info:
        read_marker_map(path, model)
    assert str(path) in str(info.value)


def test_a_label_missing_from_the_file(model, raise120):
    mm = mapping(model, NINE, labels=[*(n.lower() for n in NINE[:-1]), "elbow_med"])
    with pytest.raises(MarkerMapError, match="'elbow_med' are not in synthetic trial"):
        solve_ik(model, trial(model, raise120), mm, hold=HELD)


@pytest.mark.parametrize(
    "names, match",
    [
        (("IJ", "C7", "AA", "TS", "AI", "EL", "EM"), "thorax undetermined: it maps 2 thorax marker"),
        (("IJ", "C7", "PX", "AA", "TS", "AI", "EL_EM_mid"), "leaves the humerus undetermined"),
        (("IJ", "C7", "PX", "EL", "EM"), "leaves the scapula undetermined \\(markers on it: none\\)"),
        (("IJ", "C7", "PX", "TS", "AI"), "leaves the humerus undetermined"),
        (("IJ", "C7", "PX"), "thorax markers only"),
    ],
)
def test_a_map_that_leaves_a_body_undetermined(model, raise120, names, match):
    with pytest.raises(MarkerMapError, match=match):
        solve_ik(model, trial(model, raise120, names), mapping(model, names), hold=HELD)


def test_unknown_hold(model, raise120):
    with pytest.raises(ValueError, match="unknown coordinate 'elbow'"):
        solve_ik(model, trial(model, raise120), mapping(model), hold={"elbow": 0.0})


# ----------------------------------------------------------------------------------------------
# The solve


def test_noise_free_lab_trial_is_solved_exactly(model, raise120):
    """Rotated, shifted Z-up laboratory, 9 markers with midpoints: the coordinates come back to 1e-7."""
    R, o = lab_frame("z")
    with pytest.warns(UndeterminedCoordinateWarning) as record:
        res = solve_ik(model, trial(model, raise120, R=R, o=o), mapping(model), cutoff_hz=None)
    assert len(record) == 1
    message = str(record[0].message)
    assert all(name in message for name in HOLDABLE)
    assert res.held == HELD
    assert res.up == res.up_detected == "z"
    # Gauss-Newton stops once a step is below 1e-4 rad; the steps shrink about 100-fold each, so what is
    # left is about 1e-6 rad, i.e. 1e-6 rad × 0.3 m = 3e-4 mm at the markers
    assert np.nanmax(res.residuals_mm) < 1e-3
    err = rotation_errors_deg(model, raise120.q, res.q)
    assert max(e[0] for e in err.values()) < 1e-5, err
    np.testing.assert_allclose(res.thorax_rotation, np.broadcast_to(R, res.thorax_rotation.shape), atol=1e-12)
    np.testing.assert_allclose(res.thorax_origin, np.broadcast_to(o, res.thorax_origin.shape), atol=1e-12)


def test_noisy_trial_in_mm_with_gaps(tmp_path, model, raise120):
    """1 mm noise, a Y-up laboratory, a .trc in mm with empty cells and zero dropouts: angles within 2° and 1°."""
    R, o = lab_frame("y", angle=-1.1, shift=(1.5, 0.9, -0.4))
    markers = trial(model, raise120, noise_m=1e-3, R=R, o=o)
    pos = {k: v.copy() for k, v in markers.positions_m.items()}
    pos["aa"][40:46] = np.nan  # the scapula stays determined by AC, TS, AI
    pos["em"][100:104] = 0.0  # a zero dropout: the humerus loses its axial rotation, interpolated
    pos["ij"][150:170] = np.nan  # the thorax keeps IJ_C7_mid and PX_T8_mid ... and still has 2: filled
    path = tmp_path / "trial.trc"
    io.write_markers(path, pos, markers.t)
    text = path.read_text().replace("\tnan", "\t")
    path.write_text(text)
    raw = io.read_marker_file(path)
    assert np.isnan(raw.positions_m["aa"][40:46]).all() and (raw.positions_m["em"][100] == 0).all()
    res = solve_ik(model, raw, mapping(model), hold=HELD, max_gap_s=0.25)
    assert res.up == "y"
    assert np.isnan(res.residuals_mm[40:46, 4]).all() and np.isnan(res.residuals_mm[100:104, 8]).all()
    assert res.filled[100:104, 8].all() and res.filled[150:170, 0].all() and not res.filled[40:46, 4].any()
    # residuals: 1 mm per axis, less what the fit absorbs: 6 degrees of freedom (8 free coordinates, 2
    # constraints) out of the 18 coordinates of the 6 non-thorax markers, so sqrt(3 (18 - 6) / 18) mm
    expected = np.sqrt(3.0 * (18.0 - 6.0) / 18.0)
    assert 0.9 * expected < res.rms_mm() < 1.1 * expected, res.rms_mm()
    err = rotation_errors_deg(model, raise120.q, res.motion.q)
    assert err["scapula"][1] < 2.0 and err["humerus"][1] < 1.0, err
    elevation = [shoulder.humerothoracic_angles_deg(model, model.create_data(), m.q)[:, 1] for m in (raise120, res.motion)]
    assert np.abs(elevation[1] - elevation[0]).max() < 1.0
    phi = np.array([scapulothoracic_residual(model, model.create_data(), q) for q in res.q])
    assert np.abs(phi).max() < 1e-9
    phi = np.array([scapulothoracic_residual(model, model.create_data(), q) for q in res.motion.q])
    assert np.abs(phi).max() < 1e-9


def test_thorax_relative_file_with_ij_at_the_origin(model, raise120):
    """IJ at exactly (0, 0, 0) in every frame is a real position, not a gap."""
    A = np.asarray(model.isb_frames["thorax"].rotation)
    markers = trial(model, raise120, R=A.T, o=-A.T @ model.landmarks["IJ"].position)  # thorax ISB axes, IJ origin
    assert np.all(markers.positions_m["ij"] == 0.0)
    assert not missing_samples(np.stack(list(markers.positions_m.values()), 1)).any()
    res = solve_ik(model, markers, mapping(model), hold=HELD, cutoff_hz=None)
    assert res.up == "y" and np.nanmax(res.residuals_mm) < 1e-3  # as in the noise-free laboratory trial


def test_forearm_markers_determine_elbow_and_pronation(model):
    """With RS and US the hinges are solved (no warning); the elbow is held in its range."""
    motion = elevation_motion(model, 90.0, elbow=lambda t: 0.3 + 0.6 * np.sin(t), pronation=lambda t: 1.2 + 0.3 * t)
    names = (*NINE, "RS", "US")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = solve_ik(model, trial(model, motion, names), mapping(model, names), cutoff_hz=None, hold={"clavicle_axial_rotation": "rhythm"})
    assert set(res.held) == {"clavicle_axial_rotation"}
    j = model.joints
    np.testing.assert_allclose(res.q[:, j["hu"].idx_q], motion.q[:, j["hu"].idx_q], atol=1e-7)
    np.testing.assert_allclose(res.q[:, j["ru"].idx_q], motion.q[:, j["ru"].idx_q], atol=1e-7)


def test_elbow_stays_in_its_range(model):
    """Forearm markers of a hyperextended elbow (-20°, beyond the range's -10°): the hinge stops at its bound."""
    motion = elevation_motion(model, 60.0)
    names = (*NINE, "RS", "US")
    j = model.joints["hu"]
    q = motion.q.copy()
    q[:, j.idx_q] = np.deg2rad(-20.0)
    markers = trial(model, type(motion)(**{**motion.__dict__, "q": q}), names)
    res = solve_ik(model, markers, mapping(model, names), cutoff_hz=None, hold={"clavicle_axial_rotation": "rhythm"})
    np.testing.assert_allclose(res.q[:, j.idx_q], j.range_rad[0, 0], atol=1e-12)
    assert np.nanmax(res.residuals_mm[:, -2:]) > 10.0  # the forearm markers are left where the bound keeps them
    assert np.abs([scapulothoracic_residual(model, model.create_data(), qk) for qk in res.q]).max() < 1e-9


def test_clavicle_marker_off_its_axis_determines_its_axial_rotation(model, raise120):
    names = (*NINE, "SC")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = solve_ik(model, trial(model, raise120, names), mapping(model, names), cutoff_hz=None,
                       hold={"elbow_flexion": 0.0, "forearm_pronation": np.pi / 2})  # fmt: skip
    assert "clavicle_axial_rotation" not in res.held
    assert rotation_errors_deg(model, raise120.q, res.q)["clavicle"][0] < 1e-5


def test_a_held_value_is_used(model, raise120):
    res = solve_ik(model, trial(model, raise120), mapping(model), cutoff_hz=None, hold={**HELD, "clavicle_axial_rotation": np.deg2rad(20.0)})
    np.testing.assert_allclose(res.motion.angles_deg()["clavicle_z"], 20.0, atol=1e-6)
    assert np.nanmax(res.residuals_mm) < 1e-3  # the clavicle's axial rotation moves none of these markers


# ----------------------------------------------------------------------------------------------
# Gaps that cannot be bridged


def test_a_long_gap_names_marker_and_frames(model, raise120):
    markers = trial(model, raise120)
    markers.positions_m["el"][60:120] = np.nan
    with pytest.raises(MotionError, match=r"marker 'el' is missing in frames 60-119 .* humerus undetermined .* longer than 10 frames"):
        solve_ik(model, markers, mapping(model), hold=HELD)


def test_a_gap_at_the_start(model, raise120):
    markers = trial(model, raise120)
    markers.positions_m["em"][:3] = 0.0  # zeros for a dropout; the humerus's axial rotation is then undetermined
    with pytest.raises(MotionError, match="marker 'em' is missing in frames 0-2 .* at the start of the trial"):
        solve_ik(model, markers, mapping(model), hold=HELD)


def test_a_thorax_gap(model, raise120):
    markers = trial(model, raise120)
    markers.positions_m["px_t8_mid"][50:80] = np.nan
    with pytest.raises(MotionError, match="'px_t8_mid' is missing in frames 50-79 .* the thorax"):
        solve_ik(model, markers, mapping(model), hold=HELD)


def test_a_marker_never_seen(model, raise120):
    markers = trial(model, raise120)
    markers.positions_m["ac"][:] = np.nan
    with pytest.raises(MotionError, match="'ac' \\(mapped to AC\\) is missing in every frame"):
        solve_ik(model, markers, mapping(model), hold=HELD)


def test_wrong_units(model, raise120):
    markers = trial(model, raise120)
    scaled = io.Markers(markers.t, {k: 1e3 * v for k, v in markers.positions_m.items()}, markers.rate_hz, "metres.trc")
    with pytest.raises(MotionError, match="metres.trc: the thorax markers are 1e\\+03 times as far apart"):
        solve_ik(model, scaled, mapping(model), hold=HELD)


# ----------------------------------------------------------------------------------------------
# Files and full elevation


def test_kabsch_fit_is_exact_on_a_rigid_motion(rng):
    x = rng.normal(size=(5, 3))
    R = np.array([pin.exp3(rng.normal(size=3)) for _ in range(4)])
    o = rng.normal(size=(4, 3))
    y = np.einsum("nij,kj->nki", R, x) + o[:, None]
    w = np.ones((4, 5))
    w[1, 2] = 0.0
    y[1, 2] = 1e6  # ignored
    Rf, of = fit_thorax(x, y, w)
    np.testing.assert_allclose(Rf, R, atol=1e-12)
    np.testing.assert_allclose(of, o, atol=1e-12)


def test_round_trip_trc_through_read_motion(tmp_path, model, raise120):
    """write_markers -> read_motion(markers=map.toml) -> the motion's ISB angles."""
    names = NINE
    labels = ["LAB:" + n.lower() for n in names]
    R, o = lab_frame("z", angle=2.0)
    markers = trial(model, raise120, names, R=R, o=o, labels=labels)
    io.write_markers(tmp_path / "trial.trc", markers.positions_m, markers.t)
    (tmp_path / "map.toml").write_text("[markers]\n" + "".join(f'{n.lower()} = "{n}"\n' for n in names))
    motion = shoulder.read_motion(tmp_path / "trial.trc", model, markers=tmp_path / "map.toml", cutoff_hz=None, hold=HELD)
    assert np.abs(motion.angles - raise120.angles).max() < np.deg2rad(1e-5)
    assert np.abs(motion.v - raise120.v).max() < 1e-5


def test_abduction_to_155_degrees(model):
    """A frontal-plane abduction to 155° solves; the GH elevation leaves DAS4's range (warned, kept)."""
    motion = elevation_motion(model, 155.0, start_deg=10.0, plane_deg=0.0, axial_deg=0.0, duration_s=3.0)
    R, o = lab_frame("z")
    with pytest.warns(UserWarning, match="joint gh is out of its range"):
        res = solve_ik(model, trial(model, motion, noise_m=1e-3, R=R, o=o, seed=7), mapping(model), hold=HELD)
    elevation = shoulder.humerothoracic_angles_deg(model, model.create_data(), res.motion.q)[:, 1]
    assert elevation.max() > 154.0
    err = rotation_errors_deg(model, motion.q, res.motion.q)
    assert err["scapula"][1] < 2.0 and err["humerus"][1] < 1.0, err
    assert np.abs(np.diff(res.q, axis=0)).max() < 0.05  # no jump between frames


def test_command_line_solve_writes_the_inverse_kinematics(tmp_path, model, capsys):
    """`shoulder solve trial.trc --markers map.toml --hold elbow_flexion=0 --gh clearance --out DIR`."""
    import json

    from shoulder.cli import main

    motion = elevation_motion(model, 100.0, duration_s=0.6, rate_hz=50.0)
    A = np.asarray(model.isb_frames["thorax"].rotation)
    labels = ["IJ", "CentIJC7", "CentPXT8", "AC", "AA", "TS", "AI", "EL", "EM"]
    markers = trial(model, motion, NINE, noise_m=1e-3, R=A.T, o=-A.T @ model.landmarks["IJ"].position, labels=labels)
    io.write_markers(tmp_path / "trial.trc", markers.positions_m, markers.t)
    (tmp_path / "map.toml").write_text("[markers]\n" + "".join(f'{lab} = "{n}"\n' for lab, n in zip(labels, NINE)) + "[weights]\nAA = 2.0\n")
    out = tmp_path / "out"
    code = main(["solve", str(tmp_path / "trial.trc"), "--markers", str(tmp_path / "map.toml"), "--hold", "elbow_flexion=0",
                 "--hold", "forearm_pronation=90", "--hold", "clavicle_axial_rotation=rhythm", "--gh", "clearance",
                 "--out", str(out), "--no-progress", "--workers", "1"])  # fmt: skip
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "warning" not in captured.err and "RMS residual" in captured.out
    import pandas as pd

    residuals = pd.read_csv(out / "ik_residuals_mm.csv", index_col="time_s")
    assert list(residuals.columns) == labels and len(residuals) == len(motion.t)
    assert 0.5 < np.sqrt(np.nanmean(residuals.to_numpy() ** 2)) < 2.5
    meta = json.loads((out / "metadata.json").read_text())["parameters"]["inverse_kinematics"]
    assert meta["marker_map"]["weights"]["AA"] == 2.0 and meta["held"]["elbow_flexion"] == 0.0 and meta["cutoff_hz"] == 6.0
    back = shoulder.read_motion(out / "ik_coordinates.mot", model)
    assert np.abs(back.angles - shoulder.read_angles_csv(out / "ik_angles.csv", model).angles).max() < 1e-9
    assert (out / "ik_residuals.png").stat().st_size > 10_000


@pytest.mark.parametrize("hold, match", [("elbow=0", "NAME=DEG with NAME one of"), ("elbow_flexion=ten", "'ten' is not an angle")])
def test_command_line_bad_hold(tmp_path, hold, match, capsys):
    from shoulder.cli import main

    (tmp_path / "t.trc").write_text("x")
    (tmp_path / "m.toml").write_text('[markers]\naa = "AA"\n')
    assert main(["solve", str(tmp_path / "t.trc"), "--markers", str(tmp_path / "m.toml"), "--hold", hold, "--muscles", "quental"]) == 1
    err = capsys.readouterr().err
    assert "--hold" in err and match in err


# ----------------------------------------------------------------------------------------------
# Scaling from a static trial


def static_trial(model, names, frames=20, noise_m=0.0):
    motion = elevation_motion(model, 20.0, start_deg=20.0, duration_s=(frames - 1) / 100.0)  # still
    return trial(model, motion, names, noise_m=noise_m, R=lab_frame("z")[0], o=np.array([0.2, 0.4, 1.1]))


SCALE_SET = (*NINE, "C7", "T8", "PX", "RS", "US", "RS_US_mid")


def test_scale_recovers_the_subject(tmp_path):
    """Markers of a model scaled to 1.92 m give back its length scale, and the subject file loads it."""
    from shoulder.kinematics.scaling import fit_scale, write_subject

    reference = shoulder.load_model(muscles=None)
    subject = shoulder.load_model(height_m=1.92, muscles=None)
    fit = fit_scale(reference, static_trial(subject, SCALE_SET), mapping(reference, SCALE_SET))
    assert fit.length_scale == pytest.approx(subject.length_scale, rel=1e-12)
    assert set(fit.segment_scale) == {"thorax", "scapula", "humerus"}  # RS, US: one each on radius and ulna; RS_US_mid spans both
    assert all(f == pytest.approx(subject.length_scale, rel=1e-12) for f in fit.segment_scale.values())
    path = write_subject(tmp_path / "s.json", fit, mass_kg=70.0)
    again = shoulder.load_model(subject=path, muscles=None)
    assert again.length_scale == pytest.approx(subject.length_scale, rel=1e-12) and again.subject.mass_kg == 70.0
    assert again.subject.height_m == pytest.approx(1.92, rel=1e-12)


def test_scale_per_body_and_noise(model):
    """A humerus 10 % longer than the rest: its factor shows it; 1 mm noise moves the scale by under 1 %."""
    from shoulder.kinematics.scaling import fit_scale

    reference = shoulder.load_model(muscles=None)
    markers = static_trial(reference, SCALE_SET, frames=50, noise_m=1e-3)
    pos = dict(markers.positions_m)
    mid = 0.5 * (pos["el"] + pos["em"])
    pos["el"], pos["em"] = mid + 1.1 * (pos["el"] - mid), mid + 1.1 * (pos["em"] - mid)
    fit = fit_scale(reference, io.Markers(markers.t, pos, markers.rate_hz, "static"), mapping(reference, SCALE_SET))
    assert fit.segment_scale["humerus"] == pytest.approx(1.1, abs=0.01)
    assert fit.segment_scale["scapula"] == pytest.approx(1.0, abs=0.01)
    assert fit.segment_scale["thorax"] == pytest.approx(1.0, abs=0.01)


def test_scale_errors(tmp_path, model):
    from shoulder.kinematics.scaling import fit_scale, read_subject

    names = ("IJ", "AA", "EL")
    with pytest.raises(MarkerMapError, match="no two mapped markers"):
        fit_scale(model, static_trial(model, names), mapping(model, names))
    markers = static_trial(model, SCALE_SET)
    big = io.Markers(markers.t, {k: 10 * v for k, v in markers.positions_m.items()}, markers.rate_hz, "cm-as-mm.trc")
    with pytest.raises(MotionError, match="cm-as-mm.trc: the .* markers are .* times as far apart"):
        fit_scale(model, big, mapping(model, SCALE_SET))
    (tmp_path / "x.json").write_text('{"format": "other"}')
    with pytest.raises(MotionError, match="not a subject file"):
        read_subject(tmp_path / "x.json")


def test_command_line_scale(tmp_path, capsys):
    from shoulder.cli import main

    subject = shoulder.load_model(height_m=1.70, muscles=None)
    markers = static_trial(subject, SCALE_SET)
    io.write_markers(tmp_path / "static.trc", markers.positions_m, markers.t)
    (tmp_path / "map.toml").write_text("[markers]\n" + "".join(f'{n.lower()} = "{n}"\n' for n in SCALE_SET))
    assert main(["scale", str(tmp_path / "static.trc"), "--markers", str(tmp_path / "map.toml"), "--mass-kg", "70"]) == 0
    assert "length scale" in capsys.readouterr().out
    loaded = shoulder.load_model(subject=tmp_path / "static.subject.json", muscles=None)
    assert loaded.length_scale == pytest.approx(subject.length_scale, rel=1e-9)
    assert main(["scale", str(tmp_path / "static.trc"), "--markers", str(tmp_path / "map.toml"), "--mass-kg", "70"]) == 1  # exists


def test_user_cluster_markers(model, raise120):
    """A humerus cluster of the user's (with_markers) instead of the epicondyles: the humerus comes back."""
    user = with_markers(model, {"HUM1": ("humerus", (0.03, -0.15, 0.02)), "HUM2": ("humerus", (0.0, -0.18, 0.05)),
                                "HUM3": ("humerus", (-0.02, -0.2, 0.02))}, scale=False)  # fmt: skip
    names = ("IJ", "IJ_C7_mid", "PX_T8_mid", "AA", "TS", "AI", "HUM1", "HUM2", "HUM3")
    res = solve_ik(user, trial(user, raise120, names), mapping(user, names), cutoff_hz=None, hold=HELD)
    assert max(e[0] for e in rotation_errors_deg(user, raise120.q, res.q).values()) < 1e-5


def test_the_map_up_that_the_thorax_contradicts(model, raise120):
    R, o = lab_frame("y")
    with pytest.warns(UserWarning, match="the map says up = 'z' but the thorax's y axis is nearest the laboratory's y axis"):
        res = solve_ik(model, trial(model, raise120, R=R, o=o), mapping(model, up="z"), hold=HELD)
    assert res.up == "z" and res.up_detected == "y" and np.median(res.thorax_tilt_deg) > 80.0


def test_c3d_through_a_map(tmp_path, model, raise120):
    R, o = lab_frame("z")
    markers = trial(model, raise120, R=R, o=o)
    io.write_markers(tmp_path / "trial.c3d", markers.positions_m, markers.t)
    (tmp_path / "map.toml").write_text("[markers]\n" + "".join(f'{n.lower()} = "{n}"\n' for n in NINE))
    motion = shoulder.read_motion(tmp_path / "trial.c3d", model, markers=tmp_path / "map.toml", cutoff_hz=None, hold=HELD)
    # float32 coordinates in the C3D file: about 1e-4 mm at 1.5 m from the origin, over the 68 mm between
    # the epicondyles about 1e-4 degrees
    assert np.rad2deg(np.abs(motion.angles - raise120.angles)).max() < 1e-3


def test_a_map_with_an_angle_file(tmp_path, model, raise120):
    shoulder.write_angles_csv(tmp_path / "a.csv", raise120)
    (tmp_path / "map.toml").write_text('[markers]\naa = "AA"\n')
    with pytest.raises(MotionError, match="a.csv: a marker map applies to marker files"):
        shoulder.read_motion(tmp_path / "a.csv", model, markers=tmp_path / "map.toml")


def test_batch_method_agrees_with_the_sequential_one(model):
    """Key frames in order, the frames between as one batch: the same solution (to 0.02°), exact without noise."""
    motion = elevation_motion(model, 150.0, start_deg=10.0, duration_s=1.5)
    exact = solve_ik(model, trial(model, motion), mapping(model), hold=HELD, cutoff_hz=None, method="batch")
    # without noise, what is left is below the step tolerance of 1e-4 rad (the steps shrink at least tenfold)
    assert max(e[0] for e in rotation_errors_deg(model, motion.q, exact.q).values()) < np.rad2deg(1e-4)
    markers = trial(model, motion, noise_m=1e-3, seed=3)
    markers.positions_m["ts"][30:34] = np.nan
    runs = {m: solve_ik(model, markers, mapping(model), hold=HELD, cutoff_hz=None, method=m) for m in ("sequential", "batch")}
    assert max(e[0] for e in rotation_errors_deg(model, runs["sequential"].q, runs["batch"].q).values()) < 0.02
    assert runs["batch"].constraint_m.max() < 1e-9
    assert abs(runs["batch"].rms_mm() - runs["sequential"].rms_mm()) < 1e-4


def test_batch_method_at_a_hinge_bound(model):
    """Frames whose step crosses the elbow's range go back to the sequential solve, which pins the hinge."""
    motion = elevation_motion(model, 60.0, duration_s=0.5)
    names = (*NINE, "RS", "US")
    j = model.joints["hu"]
    q = motion.q.copy()
    q[:, j.idx_q] = np.deg2rad(-20.0)
    markers = trial(model, type(motion)(**{**motion.__dict__, "q": q}), names)
    res = solve_ik(model, markers, mapping(model, names), cutoff_hz=None, hold={"clavicle_axial_rotation": "rhythm"}, method="batch")
    np.testing.assert_allclose(res.q[:, j.idx_q], j.range_rad[0, 0], atol=1e-12)


def test_command_line_solves_a_recorded_155_degree_abduction(tmp_path, model, capsys):
    """The issue's case from file to results folder: a thorax-relative trial (IJ at the origin in every frame), in
    mm, 9 markers with the thorax midpoints and no forearm marker, 1 mm of noise, to 155° of frontal-plane
    abduction; `shoulder solve --gh clearance --out` solves every frame.

    The elbow, which no marker determines, is held at 10° of flexion. Held fully extended, the forearm's rotation
    (ru) has next to no muscle in one direction near the top (the noise-free motion needs 1e-4 N·m of reserve
    there; the pronator teres' path is defective near full extension, docs/muscles.md), and the noisy trial then
    has a frame the muscles cannot hold: the error names that frame and ru_angle (checked)."""
    from shoulder.cli import main

    motion = elevation_motion(model, 155.0, start_deg=10.0, plane_deg=0.0, axial_deg=0.0, duration_s=3.0, rate_hz=20.0)
    A = np.asarray(model.isb_frames["thorax"].rotation)
    labels = ["IJ", "CentIJC7", "CentPXT8", "AC", "AA", "TS", "AI", "EL", "EM"]
    markers = trial(model, motion, NINE, noise_m=1e-3, R=A.T, o=-A.T @ model.landmarks["IJ"].position, labels=labels)
    markers.positions_m["IJ"][:] = 0.0  # a thorax-relative file: IJ is the origin, exactly, in every frame
    io.write_markers(tmp_path / "trial.trc", markers.positions_m, markers.t)
    assert "\tmm\t" in (tmp_path / "trial.trc").read_text()
    (tmp_path / "map.toml").write_text("[markers]\n" + "".join(f'{lab} = "{n}"\n' for lab, n in zip(labels, NINE)))
    args = ["solve", str(tmp_path / "trial.trc"), "--markers", str(tmp_path / "map.toml"), "--hold", "forearm_pronation=90",
            "--gh", "clearance", "--no-progress", "--workers", "1"]  # fmt: skip
    assert main([*args, "--hold", "elbow_flexion=0", "--out", str(tmp_path / "extended")]) == 1
    err = capsys.readouterr().err
    assert "no activations in [0, 1] balance the motion" in err and "ru_angle" in err and "frame " in err
    out = tmp_path / "out"
    code = main([*args, "--hold", "elbow_flexion=10", "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    import pandas as pd

    residuals = pd.read_csv(out / "ik_residuals_mm.csv", index_col="time_s")
    assert len(residuals) == len(motion.t) and 0.5 < np.sqrt(np.nanmean(residuals.to_numpy() ** 2)) < 2.5
    elevation = pd.read_csv(out / "clearance" / "kinematics" / "humerothoracic_deg.csv", index_col="time_s")["elevation"]
    assert len(elevation) == len(motion.t) and elevation.max() > 153.0  # no frame dropped, the top reached
    force = pd.read_csv(out / "clearance" / "joint" / "gh_force_N.csv", index_col="time_s")["magnitude"]
    assert np.all(np.isfinite(force)) and 300.0 < force.max() < 2000.0
