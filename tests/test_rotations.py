"""Tests of shoulder.math.rotations: Euler angles, matrices and angular kinematics."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from shoulder.errors import GeometryError
from shoulder.math.rotations import (
    GIMBAL_LOCK_TOLERANCE,
    SEQUENCES,
    angular_acceleration,
    angular_velocity,
    euler_kinematics,
    euler_to_matrix,
    matrix_to_euler,
    rotation_about,
    skew,
    unskew,
)

TAIT_BRYAN = [s for s in SEQUENCES if s[0] != s[2]]
PROPER = [s for s in SEQUENCES if s[0] == s[2]]
MIDDLES = ["positive", "negative"]


def wrap(a):
    """Angle difference wrapped to (-pi, pi]."""
    return np.angle(np.exp(1j * np.asarray(a)))


def parity(seq: str) -> float:
    i, j = "XYZ".index(seq[0]), "XYZ".index(seq[1])
    return 1.0 if (j - i) % 3 == 1 else -1.0


def middle_range(seq: str, proper_middle: str) -> tuple[float, float]:
    if seq[0] != seq[2]:
        return -np.pi / 2, np.pi / 2
    return (0.0, np.pi) if proper_middle == "positive" else (-np.pi, 0.0)


def random_angles(rng, seq, proper_middle, shape, margin=1e-3):
    """Angles inside the principal range, away from gimbal lock (so they are unique)."""
    lo, hi = middle_range(seq, proper_middle)
    a = rng.uniform(-np.pi, np.pi, shape + (3,))
    a[..., 1] = rng.uniform(lo + margin, hi - margin, shape)
    return a


# --------------------------------------------------------------------------- elementary


def test_rotation_about_right_hand_rule():
    e = np.eye(3)
    np.testing.assert_allclose(rotation_about("Z", np.pi / 2) @ e[0], e[1], atol=1e-15)
    np.testing.assert_allclose(rotation_about("X", np.pi / 2) @ e[1], e[2], atol=1e-15)
    np.testing.assert_allclose(rotation_about("y", np.pi / 2) @ e[2], e[0], atol=1e-15)
    assert rotation_about("X", np.zeros((4, 2))).shape == (4, 2, 3, 3)
    with pytest.raises(GeometryError, match="axis"):
        rotation_about("W", 0.1)


def test_skew_unskew():
    rng = np.random.default_rng(1)
    v, w = rng.normal(size=(2, 5, 7, 3))
    S = skew(v)
    assert S.shape == (5, 7, 3, 3)
    np.testing.assert_allclose(np.einsum("...ij,...j->...i", S, w), np.cross(v, w), atol=1e-14)
    np.testing.assert_allclose(S, -np.swapaxes(S, -1, -2), atol=0)
    np.testing.assert_allclose(unskew(S), v, atol=0)
    # unskew uses the skew part only
    np.testing.assert_allclose(unskew(S + np.eye(3)), v, atol=1e-15)
    with pytest.raises(GeometryError):
        skew(np.zeros(4))
    with pytest.raises(GeometryError):
        unskew(np.zeros((3, 4)))


# --------------------------------------------------------------------------- matrices


@pytest.mark.parametrize("seq", SEQUENCES)
def test_euler_to_matrix_matches_scipy(seq):
    rng = np.random.default_rng(2)
    angles = rng.uniform(-np.pi, np.pi, (6, 50, 3))
    R = euler_to_matrix(angles, seq)
    assert R.shape == (6, 50, 3, 3)
    expected = Rotation.from_euler(seq, angles.reshape(-1, 3)).as_matrix().reshape(R.shape)
    np.testing.assert_allclose(R, expected, atol=1e-14)


@pytest.mark.parametrize("proper_middle", MIDDLES)
@pytest.mark.parametrize("seq", SEQUENCES)
def test_round_trip_random(seq, proper_middle):
    rng = np.random.default_rng(3)
    angles = random_angles(rng, seq, proper_middle, (4, 250))
    R = euler_to_matrix(angles, seq)
    back = matrix_to_euler(R, seq, proper_middle=proper_middle)
    assert back.shape == angles.shape
    # away from gimbal lock the angles are unique in the principal range
    np.testing.assert_allclose(wrap(back - angles), 0.0, atol=1e-11)
    np.testing.assert_allclose(euler_to_matrix(back, seq), R, atol=1e-12)


@pytest.mark.parametrize("seq", PROPER)
def test_proper_middle_conventions_are_the_same_rotation(seq):
    rng = np.random.default_rng(4)
    R = Rotation.random(300, random_state=rng).as_matrix()
    pos = matrix_to_euler(R, seq, proper_middle="positive")
    neg = matrix_to_euler(R, seq, proper_middle="negative")
    assert (pos[:, 1] >= 0).all() and (pos[:, 1] <= np.pi).all()
    assert (neg[:, 1] <= 0).all() and (neg[:, 1] >= -np.pi).all()
    np.testing.assert_allclose(neg[:, 1], -pos[:, 1], atol=1e-15)
    np.testing.assert_allclose(wrap(neg[:, [0, 2]] - pos[:, [0, 2]] - np.pi), 0.0, atol=1e-12)


@pytest.mark.parametrize("seq", TAIT_BRYAN)
def test_tait_bryan_middle_range_ignores_proper_middle(seq):
    R = Rotation.random(200, random_state=5).as_matrix()
    a = matrix_to_euler(R, seq)
    assert (np.abs(a[:, 1]) <= np.pi / 2).all()
    np.testing.assert_array_equal(a, matrix_to_euler(R, seq, proper_middle="negative"))


def lock_values(seq, proper_middle):
    """The middle angles at gimbal lock, with the sign sigma: R = R_a1(t1 + sigma t3) R_a2(t2)."""
    s = parity(seq)
    if seq[0] != seq[2]:
        # R_j(+-pi/2) e_k = +-s e_i
        return [(np.pi / 2, s), (-np.pi / 2, -s)]
    # R_j(0) e_i = e_i, R_j(+-pi) e_i = -e_i
    return [(0.0, 1.0), (np.pi if proper_middle == "positive" else -np.pi, -1.0)]


@pytest.mark.parametrize("proper_middle", MIDDLES)
@pytest.mark.parametrize("seq", SEQUENCES)
def test_exact_gimbal_lock(seq, proper_middle):
    rng = np.random.default_rng(6)
    for b, sigma in lock_values(seq, proper_middle):
        angles = rng.uniform(-np.pi, np.pi, (200, 3))
        angles[:, 1] = b
        R = euler_to_matrix(angles, seq)
        back = matrix_to_euler(R, seq, proper_middle=proper_middle)
        np.testing.assert_allclose(euler_to_matrix(back, seq), R, atol=1e-12)
        # deterministic: theta3 = 0 and theta1 carries the whole remaining rotation
        np.testing.assert_array_equal(back[:, 2], 0.0)
        np.testing.assert_allclose(wrap(back[:, 0] - (angles[:, 0] + sigma * angles[:, 2])), 0.0, atol=1e-12)
        np.testing.assert_allclose(back[:, 1], b, atol=1e-14)
        lo, hi = middle_range(seq, proper_middle)
        assert ((back[:, 1] >= lo) & (back[:, 1] <= hi)).all()


@pytest.mark.parametrize("proper_middle", MIDDLES)
@pytest.mark.parametrize("seq", SEQUENCES)
def test_near_gimbal_lock(seq, proper_middle):
    rng = np.random.default_rng(7)
    lo, hi = middle_range(seq, proper_middle)
    for b, sigma in lock_values(seq, proper_middle):
        inward = 1.0 if b <= lo + 1e-3 else -1.0  # step from the lock value into the range
        for delta in [1e-9, 1e-10, 1e-11, 1e-12, 3e-13, 1e-13, 3e-14, 1e-15]:
            angles = rng.uniform(-np.pi, np.pi, (200, 3))
            angles[:, 1] = b + inward * delta
            R = euler_to_matrix(angles, seq)
            back = matrix_to_euler(R, seq, proper_middle=proper_middle)
            # R round-trips to 1e-12 at every distance from lock (inside and outside the tolerance).
            np.testing.assert_allclose(euler_to_matrix(back, seq), R, atol=1e-12, err_msg=f"delta={delta}")
            np.testing.assert_allclose(back[:, 1], angles[:, 1], atol=1e-12)
            # The combination theta1 + sigma theta3 is well conditioned everywhere.
            combo = wrap(back[:, 0] + sigma * back[:, 2] - (angles[:, 0] + sigma * angles[:, 2]))
            np.testing.assert_allclose(combo, 0.0, atol=1e-11)
            if delta >= 1e-9:
                # The angles are unique here but ill conditioned: rounding of ~1e-16 in R
                # becomes ~1e-16 / delta = 1e-7 in theta1 and theta3 separately.
                np.testing.assert_allclose(wrap(back - angles), 0.0, atol=1e-6)
            if delta <= GIMBAL_LOCK_TOLERANCE / 2:
                np.testing.assert_array_equal(back[:, 2], 0.0)


@settings(max_examples=300, deadline=None)
@given(
    seq=st.sampled_from(SEQUENCES),
    proper_middle=st.sampled_from(MIDDLES),
    angles=st.lists(st.floats(-4.0, 4.0, allow_nan=False), min_size=3, max_size=3),
)
def test_round_trip_property(seq, proper_middle, angles):
    R = euler_to_matrix(np.array(angles), seq)
    back = matrix_to_euler(R, seq, proper_middle=proper_middle)
    np.testing.assert_allclose(euler_to_matrix(back, seq), R, atol=1e-12)
    lo, hi = middle_range(seq, proper_middle)
    assert lo <= back[1] <= hi
    assert (np.abs(back[[0, 2]]) <= np.pi).all()
    # idempotent: the angles of the reconstructed matrix are the same angles
    again = matrix_to_euler(euler_to_matrix(back, seq), seq, proper_middle=proper_middle)
    np.testing.assert_allclose(euler_to_matrix(again, seq), R, atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(
    seq=st.sampled_from(SEQUENCES),
    angle1=st.floats(-np.pi, np.pi),
    angle3=st.floats(-np.pi, np.pi),
    exponent=st.floats(-16.0, -8.0),
    lock=st.booleans(),
)
def test_near_lock_property(seq, angle1, angle3, exponent, lock):
    b, _ = lock_values(seq, "positive")[int(lock)]
    lo, _hi = middle_range(seq, "positive")
    b = b + (1.0 if b <= lo + 1e-3 else -1.0) * 10.0**exponent
    R = euler_to_matrix(np.array([angle1, b, angle3]), seq)
    back = matrix_to_euler(R, seq)
    np.testing.assert_allclose(euler_to_matrix(back, seq), R, atol=1e-12)


def test_random_rotations_round_trip_and_batch_shape():
    R = Rotation.random(120, random_state=8).as_matrix().reshape(2, 3, 20, 3, 3)
    for seq in SEQUENCES:
        a = matrix_to_euler(R, seq)
        assert a.shape == (2, 3, 20, 3)
        np.testing.assert_allclose(euler_to_matrix(a, seq), R, atol=1e-12)
    # a single matrix works too
    assert matrix_to_euler(np.eye(3), "YXY").shape == (3,)
    np.testing.assert_array_equal(matrix_to_euler(np.eye(3), "YXZ"), 0.0)


def test_isb_humerus_elevation_is_negative():
    # 60 degrees of abduction in the frontal plane: plane of elevation 0 (axis Y of the thorax
    # is the first rotation), elevation as a negative rotation about the floating X axis.
    R = euler_to_matrix([0.0, -np.pi / 3, 0.0], "YXY")
    a = matrix_to_euler(R, "YXY", proper_middle="negative")
    np.testing.assert_allclose(a, [0.0, -np.pi / 3, 0.0], atol=1e-15)


# --------------------------------------------------------------------------- validation


def test_invalid_matrices_name_problem_and_batch_index():
    R = np.broadcast_to(np.eye(3), (3, 4, 3, 3)).copy()
    bad = R.copy()
    bad[1, 2] *= 1.01
    with pytest.raises(GeometryError, match=r"not orthonormal at batch index \(1, 2\)"):
        matrix_to_euler(bad, "YXZ")
    bad = R.copy()
    bad[2, 0, :, 0] *= -1  # a reflection
    with pytest.raises(GeometryError, match=r"determinant -1 at batch index \(2, 0\).*reflection"):
        matrix_to_euler(bad, "YXZ")
    bad = R.copy()
    bad[0, 3, 1, 1] = np.nan
    with pytest.raises(GeometryError, match=r"NaN .*batch index \(0, 3\)"):
        matrix_to_euler(bad, "YXZ")
    with pytest.raises(GeometryError, match=r"shape \(\.\.\., 3, 3\)"):
        matrix_to_euler(np.eye(4), "YXZ")
    # tolerance: 1e-9 off orthonormal is accepted
    ok = R + 1e-9
    matrix_to_euler(ok, "ZYX")
    assert issubclass(GeometryError, ValueError)


@pytest.mark.parametrize(
    ("seq", "pattern"),
    [("XXY", "adjacent"), ("XYY", "adjacent"), ("yxz", "lower-case"), ("ABC", "only the letters"),
     ("XY", "three axis letters"), (None, "three axis letters")],
)
def test_invalid_sequences(seq, pattern):
    with pytest.raises(GeometryError, match=pattern):
        euler_to_matrix(np.zeros(3), seq)
    with pytest.raises(GeometryError, match=pattern):
        matrix_to_euler(np.eye(3), seq)


def test_invalid_options():
    with pytest.raises(GeometryError, match="proper_middle"):
        matrix_to_euler(np.eye(3), "YXY", proper_middle="up")
    with pytest.raises(GeometryError, match=r"angles must have shape"):
        euler_to_matrix(np.zeros(2), "YXZ")
    with pytest.raises(TypeError):
        matrix_to_euler(np.eye(3), "YXY", "negative")  # proper_middle is keyword-only


# --------------------------------------------------------------------------- kinematics


def trajectory(t, seq):
    """A smooth angle trajectory with its exact first and second derivatives."""
    amp = np.array([0.9, 0.6, 1.2])
    freq = np.array([1.3, 2.1, 0.7])
    phase = np.array([0.2, -0.5, 1.1])
    offset = np.array([0.1, 0.4 if seq[0] != seq[2] else 1.2, -0.3])
    arg = freq * t[..., None] + phase
    return offset + amp * np.sin(arg), amp * freq * np.cos(arg), -amp * freq**2 * np.sin(arg)


def central_difference(f, t, h):
    """Fourth-order central difference of f at t (f maps times (...) to arrays (..., m...))."""
    return (-f(t + 2 * h) + 8 * f(t + h) - 8 * f(t - h) + f(t - 2 * h)) / (12 * h)


# Tolerances of the finite-difference checks. The stencil's truncation error is
# h^4/30 * max|f^(5)| and its rounding error about (1 + 8 + 8 + 1)/12 * eps * max|f| / h.
# Along this trajectory the angle rates are at most ~2.5 rad/s, so the fifth derivative of
# R (or of omega) is bounded by about 2.5^5 * 3^5 ~ 2.4e4 (three angles, chain rule) and, with
# h = 1e-3, truncation is <= 1e-12 / 30 * 2.4e4 ~ 8e-10, rounding ~ 1.5 * 2.2e-16 / 1e-3 ~ 3e-13
# (|omega| ~ 5 adds a factor 5). A factor ~10 of safety on top gives 1e-8 for omega and 5e-8
# for omega_dot (the bound is pessimistic: the observed errors are ~1e-11); a wrong or missing
# term in either formula shows up at O(rate^2) ~ 1.
H = 1e-3
TOL_OMEGA = 1e-8
TOL_OMEGA_DOT = 5e-8


@pytest.mark.parametrize("seq", SEQUENCES)
def test_angular_velocity_against_finite_differences(seq):
    t = np.linspace(0.0, 6.0, 61)
    angles, rates, _ = trajectory(t, seq)

    def rot(tt):
        return euler_to_matrix(trajectory(tt, seq)[0], seq)

    R_dot = central_difference(rot, t, H)
    omega_fd = unskew(R_dot @ np.swapaxes(rot(t), -1, -2))
    omega = angular_velocity(angles, rates, seq)
    assert omega.shape == (61, 3)
    np.testing.assert_allclose(omega, omega_fd, atol=TOL_OMEGA)


@pytest.mark.parametrize("seq", SEQUENCES)
def test_angular_acceleration_against_finite_differences(seq):
    t = np.linspace(0.0, 6.0, 61)
    angles, rates, accelerations = trajectory(t, seq)

    def omega(tt):
        a, r, _ = trajectory(tt, seq)
        return angular_velocity(a, r, seq)

    omega_dot_fd = central_difference(omega, t, H)
    omega_dot = angular_acceleration(angles, rates, accelerations, seq)
    np.testing.assert_allclose(omega_dot, omega_dot_fd, atol=TOL_OMEGA_DOT)


def test_euler_kinematics_consistency_and_broadcasting():
    rng = np.random.default_rng(9)
    angles = rng.uniform(-np.pi, np.pi, (5, 1, 3))
    rates = rng.normal(size=(1, 4, 3))
    acc = rng.normal(size=(3,))
    R, omega, omega_dot = euler_kinematics(angles, rates, acc, "YXZ")
    assert R.shape == (5, 4, 3, 3) and omega.shape == (5, 4, 3) and omega_dot.shape == (5, 4, 3)
    np.testing.assert_allclose(R, np.broadcast_to(euler_to_matrix(angles, "YXZ"), R.shape), atol=0)
    np.testing.assert_allclose(omega, angular_velocity(angles, rates, "YXZ"), atol=0)
    np.testing.assert_allclose(omega_dot, angular_acceleration(angles, rates, acc, "YXZ"), atol=0)
    # rotating only theta1 gives omega = theta1' e_a1 exactly (the fixed first axis, here Y)
    only1 = angular_velocity(angles, np.array([0.7, 0.0, 0.0]), "YXZ")
    np.testing.assert_allclose(only1, np.broadcast_to([0.0, 0.7, 0.0], only1.shape), atol=1e-15)
