"""Motions: the abduction generator, the scapulothoracic projection, CSV tables and bad input."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import shoulder
from shoulder import ANGLE_NAMES
from shoulder.errors import ConstraintError, JointRangeError, MotionError
from shoulder.kinematics.rhythm import RHYTHM_TABLE_DEG, girdle_rhythm, quintic_time_law

COL = {name: i for i, name in enumerate(ANGLE_NAMES)}


def test_abduction_has_the_asked_shape(abduction_motion, model):
    m = abduction_motion
    assert m.t.shape == (301,) and m.t[0] == 0.0 and m.t[-1] == pytest.approx(3.0)
    assert m.q.shape == (301, model.nq) and m.v.shape == (301, model.nv) and m.a.shape == (301, model.nv)
    assert m.q_names == model.q_names and len(m.v_names) == model.nv == 14


def test_abduction_satisfies_the_scapulothoracic_constraint(abduction_motion, model, data):
    """The issue's targets, checked by Pinocchio, independently of the generator's closed-form kinematics."""
    m = abduction_motion
    phi = np.array([shoulder.scapulothoracic_residual(model, data, q) for q in m.q])
    jv = np.array([shoulder.scapulothoracic_jacobian(model, data, q) @ v for q, v in zip(m.q, m.v)])
    acc = np.array(
        [
            shoulder.scapulothoracic_jacobian(model, data, q) @ a + shoulder.scapulothoracic_bias(model, data, q, v)
            for q, v, a in zip(m.q, m.v, m.a)
        ]
    )
    assert np.abs(phi).max() <= 1e-10
    assert np.abs(jv).max() <= 1e-8
    assert np.abs(acc).max() <= 1e-6


def test_abduction_elevation_is_the_one_asked(abduction_motion, model, data):
    m = abduction_motion
    ht = shoulder.humerothoracic_angles_deg(model, data, m.q)
    s, _, _ = quintic_time_law(m.t, 3.0)
    np.testing.assert_allclose(np.deg2rad(ht[:, 1]), np.deg2rad(13.0 + 96.0 * s), atol=1e-6, rtol=0)
    np.testing.assert_allclose(ht[:, [0, 2]], 0.0, atol=1e-6)  # frontal plane, no axial rotation
    assert ht[0, 1] == pytest.approx(13.0, abs=1e-9) and ht[-1, 1] == pytest.approx(109.0, abs=1e-9)


def test_abduction_starts_and_ends_at_rest(abduction_motion):
    for k in (0, -1):
        np.testing.assert_allclose(abduction_motion.v[k], 0.0, atol=1e-14)
        np.testing.assert_allclose(abduction_motion.a[k], 0.0, atol=1e-14)


def test_velocity_and_acceleration_are_the_derivatives_of_the_configuration(model):
    """Central differences of q on a finely sampled motion (dt = 0.5 ms): error ~ dt²·|q'''|/6 < 1e-6."""
    m = shoulder.abduction(duration_s=3.0, rate_hz=2000.0, model=model)
    dt = m.t[1] - m.t[0]
    v_fd = np.array([pin.difference(model.pin_model, m.q[k - 1], m.q[k + 1]) for k in range(1, m.n_frames - 1)]) / (2 * dt)
    np.testing.assert_allclose(m.v[1:-1], v_fd, atol=1e-5)
    a_fd = (m.v[2:] - m.v[:-2]) / (2 * dt)
    np.testing.assert_allclose(m.a[1:-1], a_fd, atol=1e-5)
    assert np.abs(m.v).max() > 0.5 and np.abs(m.a).max() > 0.5  # the comparison is not between zeros


def test_projection_keeps_the_independent_angles(model):
    e = np.deg2rad(np.linspace(13.0, 109.0, 25))
    rhythm_angles, _, _ = girdle_rhythm(e)
    m = shoulder.abduction(duration_s=1.0, rate_hz=24.0, model=model)
    for name in ("clavicle_y", "clavicle_x", "clavicle_z", "scapula_x"):
        expected, _, _ = girdle_rhythm(-m.angles[:, COL["humerus_x"]])
        np.testing.assert_allclose(m.angles[:, COL[name]], expected[:, COL[name]], atol=1e-15)
    # The solved protraction and tilt stay near the rhythm (a sanity bound, not a target: see docs/motion.md).
    expected, _, _ = girdle_rhythm(-m.angles[:, COL["humerus_x"]])
    assert np.abs(np.rad2deg(m.angles[:, [3, 5]] - expected[:, [3, 5]])).max() < 15.0
    assert rhythm_angles.shape == (25, 6)


def test_rhythm_reproduces_the_table_trend():
    """Linear fit of Ludewig et al. 2009: each fitted angle within 2° of the table rows."""
    e = np.deg2rad([30.0, 60.0, 90.0, 120.0])
    fitted, _, _ = girdle_rhythm(e)
    for i, name in enumerate(RHYTHM_TABLE_DEG):
        np.testing.assert_allclose(np.rad2deg(fitted[:, i]), RHYTHM_TABLE_DEG[name], atol=2.0)


def test_rhythm_signs_move_the_bones_as_the_paper_describes(model, data):
    """Raising the arm elevates and retracts the clavicle and rotates the scapula upward."""
    m = shoulder.abduction(start_deg=30.0, stop_deg=120.0, duration_s=1.0, rate_hz=10.0, model=model)
    first, last = m.q[0], m.q[-1]
    pm, pd = model.pin_model, data.pin_data

    def where(q, name):
        pin.framesForwardKinematics(pm, pd, q)
        return pd.oMf[model.frame_id(name)].translation.copy()

    ac0, ac1 = where(first, "AC"), where(last, "AC")
    assert ac1[1] > ac0[1]  # the acromion rises (clavicle elevation)
    assert ac1[0] < ac0[0]  # and moves back (retraction)
    ai0, ai1, ts0, ts1 = where(first, "AI"), where(last, "AI"), where(first, "TS"), where(last, "TS")
    assert ai1[2] - ai0[2] > 0.02  # the inferior angle swings laterally (upward rotation)
    assert abs(ts1[2] - ts0[2]) < ai1[2] - ai0[2]


def test_motion_from_finite_differenced_angles_is_still_consistent(model, data):
    """Without given rates the angles are differentiated numerically, and the constraint still holds exactly."""
    ref = shoulder.abduction(duration_s=1.0, rate_hz=200.0, model=model)
    m = shoulder.motion_from_angles(model, ref.t, ref.angles)
    np.testing.assert_allclose(m.q, ref.q, atol=1e-12)
    for q, v, a in zip(m.q[::20], m.v[::20], m.a[::20]):
        J = shoulder.scapulothoracic_jacobian(model, data, q)
        assert np.abs(J @ v).max() < 1e-12
        assert np.abs(J @ a + shoulder.scapulothoracic_bias(model, data, q, v)).max() < 1e-10
    np.testing.assert_allclose(m.v, ref.v, atol=2e-3)  # second-order differences at 200 Hz


def test_csv_round_trip(model, tmp_path):
    ref = shoulder.abduction(duration_s=0.5, rate_hz=100.0, model=model)
    path = tmp_path / "abduction.csv"
    shoulder.write_angles_csv(path, ref)
    back = shoulder.read_angles_csv(path, model)
    np.testing.assert_allclose(back.t, ref.t, atol=1e-15)
    np.testing.assert_allclose(back.q, ref.q, atol=1e-12)
    assert back.source == str(path)


def _row(model):
    return shoulder.abduction(duration_s=0.1, rate_hz=20.0, model=model).angles


def test_nan_is_named_by_column_and_frame(model):
    angles = _row(model)
    angles[1, COL["clavicle_x"]] = np.nan
    with pytest.raises(MotionError, match=r"column 'clavicle_x' is nan at frame 1"):
        shoulder.motion_from_angles(model, np.linspace(0, 0.1, 3), angles)


def test_time_must_increase(model):
    with pytest.raises(MotionError, match=r"frame 2 \(t = 0.05 s\) does not come after frame 1 \(t = 0.05 s\)"):
        shoulder.motion_from_angles(model, [0.0, 0.05, 0.05], _row(model))


def test_angle_out_of_range_names_the_joint(model):
    angles = _row(model)
    angles[2, COL["elbow_flexion"]] = np.deg2rad(200.0)
    with pytest.raises(JointRangeError, match=r"frame 2 .*joint hu is out of its range: angle hu is 200.00°"):
        shoulder.motion_from_angles(model, [0.0, 0.05, 0.1], angles)


def test_unreachable_scapula_names_the_frame(model):
    angles = _row(model)
    angles[1, COL["clavicle_x"]] = np.deg2rad(-70.0)  # clavicle raised 70°: the scapula hangs off the thorax
    with pytest.raises(ConstraintError, match=r"frame 1 \(t = 0.05 s\): the scapula cannot reach the thorax.*TS contact point is still \+\d{2}\.\d mm"):
        shoulder.motion_from_angles(model, [0.0, 0.05, 0.1], angles)


def test_bad_shapes_and_arguments(model):
    with pytest.raises(MotionError, match=r"angles must have shape \(3, 11\)"):
        shoulder.motion_from_angles(model, [0.0, 1.0, 2.0], np.zeros((3, 9)))
    with pytest.raises(MotionError, match="at least 3 frames"):
        shoulder.motion_from_angles(model, [0.0, 1.0], _row(model)[:2])
    with pytest.raises(ValueError, match=r"rate_hz=0: must be a positive number"):
        shoulder.abduction(rate_hz=0, model=model)
    with pytest.raises(ValueError, match="between 0 and 180 degrees"):
        shoulder.abduction(stop_deg=200.0, model=model)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda h, rows: (["t", *h[1:]], rows), r"no 'time_s' column"),
        (lambda h, rows: ([c.replace("scapula_x_deg", "scapula_x") for c in h], rows), r"column scapula_x_deg \(or scapula_x_rad\) is missing \(found 'scapula_x': the unit suffix must be _deg or _rad\)"),
        (lambda h, rows: (h, [rows[0], [*rows[1][:3], "abc", *rows[1][4:]], *rows[2:]]), r"column 'clavicle_z_deg', frame 1 \(line 3\): 'abc' is not a number"),
        (lambda h, rows: (h, [rows[0], rows[1][:-1], *rows[2:]]), r"frame 1 \(line 3\) has 11 fields, the header has 12"),
        (lambda h, rows: (h, []), r"the header has no data rows"),
    ],
)
def test_bad_csv_files_are_named(model, tmp_path, edit, message):
    ref = shoulder.abduction(duration_s=0.1, rate_hz=30.0, model=model)
    good = tmp_path / "good.csv"
    shoulder.write_angles_csv(good, ref)
    lines = [line.split(",") for line in good.read_text().splitlines()]
    header, rows = edit(lines[0], lines[1:])
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join(",".join(r) for r in [header, *rows]) + "\n")
    with pytest.raises(MotionError, match=str(bad).replace(".", r"\.") + ": " + message):
        shoulder.read_angles_csv(bad, model)


def test_csv_blank_lines_both_units_and_nan_lines(model, tmp_path):
    ref = shoulder.abduction(duration_s=0.1, rate_hz=30.0, model=model)
    good = tmp_path / "good.csv"
    shoulder.write_angles_csv(good, ref)
    text = good.read_text()
    padded = tmp_path / "padded.csv"
    padded.write_text(text + "\n\n")
    np.testing.assert_allclose(shoulder.read_angles_csv(padded, model).q, shoulder.read_angles_csv(good, model).q)
    lines = text.splitlines()
    both = tmp_path / "both.csv"
    both.write_text("\n".join([lines[0] + ",humerus_x_rad"] + [row + ",0.1" for row in lines[1:]]) + "\n")
    with pytest.raises(MotionError, match="both 'humerus_x_deg' and 'humerus_x_rad' are in the header"):
        shoulder.read_angles_csv(both, model)
    cells = lines[2].split(",")
    cells[4] = "nan"  # column 4: scapula_y_deg
    nan = tmp_path / "nan.csv"
    nan.write_text("\n".join([lines[0], lines[1], ",".join(cells), *lines[3:]]) + "\n")
    with pytest.raises(MotionError, match=r"column 'scapula_y_deg', frame 1 \(line 3\) is 'nan'"):
        shoulder.read_angles_csv(nan, model)


def test_rates_without_accelerations_are_refused(model):
    ref = shoulder.abduction(duration_s=0.1, rate_hz=30.0, model=model)
    with pytest.raises(MotionError, match="give both rates and accelerations, or neither"):
        shoulder.motion_from_angles(model, ref.t, ref.angles, ref.angle_rates)


def test_missing_and_binary_csv(model, tmp_path):
    with pytest.raises(MotionError, match="file not found"):
        shoulder.read_angles_csv(tmp_path / "nope.csv", model)
    junk = tmp_path / "junk.csv"
    junk.write_bytes(bytes(range(256)))
    with pytest.raises(MotionError, match="junk.csv"):
        shoulder.read_angles_csv(junk, model)


def test_joint_angles_round_trip_the_configuration(abduction_motion, model):
    """The joint angles reported for range checks rebuild each joint's rotation."""
    from shoulder.math.rotations import euler_to_matrix

    ja = shoulder.joint_angles(model, abduction_motion)
    q = abduction_motion.q
    for name in ("sc", "ac", "gh"):
        j = model.joints[name]
        i = j.idx_q if j.kind == "spherical" else j.idx_q + 3
        R = np.array([pin.Quaternion(qq[i + 3], *qq[i : i + 3]).toRotationMatrix() for qq in q])
        np.testing.assert_allclose(euler_to_matrix(ja[name], j.sequence), R, atol=1e-12)
