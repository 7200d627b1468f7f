"""Hill muscle model (shoulder.muscles.hill): curve properties, slopes, force parts, hand values.

Finite differences: central, step h = 1e-6 on dimensionless arguments of order 1.
Error bound: truncation h²·max|f'''|/6 plus rounding ≈ 2 ε |f| / h (ε = 2.2e-16).
For these curves |f'''| ≤ 2e4 and |f| ≤ 3e2 on the grids below, so the bound is
≤ 3.4e-9 + 1.4e-7: we assert 1e-6·(1 + |f'|). Grid points are kept ≥ 2h away from
the joins of the piecewise curves, where f'' jumps and the central difference
is only O(h); the joins get their own C¹ tests.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shoulder.muscles import hill
from shoulder.muscles.hill import (
    HillError,
    HillParameters,
    active_force_length,
    force_parts,
    force_parts_derivatives,
    force_velocity,
    normalised_fibre_state,
    passive_force_length,
)

H = 1e-6
V0 = hill._FV_TOE_ZERO  # Ṽ where the force-velocity toe reaches zero
FV_JOINS = (V0, hill.FV_TOE_FROM, 0.0)
PE_JOINS = (1.0, hill.PASSIVE_LINEAR_FROM)


def central_difference(fun, x, h=H):
    return (fun(x + h)[0] - fun(x - h)[0]) / (2.0 * h)


def away_from(x, joins, h=H):
    x = np.asarray(x, float)
    for j in joins:
        x = x[np.abs(x - j) > 2.0 * h]
    return x


def assert_slope_matches(fun, x):
    f, df = fun(x)
    fd = central_difference(fun, x)
    np.testing.assert_allclose(df, fd, rtol=0.0, atol=1e-6 * (1.0 + np.max(np.abs(df))))


def assert_c1_at(fun, x0, h=1e-9):
    """Value and slope continuous across a join.

    With f C¹ and |f''| ≤ M near x0: f(x0+h) − f(x0−h) = h (f'(x0−h) + f'(x0+h)) + O(M h²),
    and |f'(x0+h) − f'(x0−h)| ≤ 2 M h. M ≤ 2.1e3 for these curves (fPE'' at L̃ = 2),
    so with h = 1e-9 both gaps are ≤ 1e-5; a kink or a jump would be of order 1.
    """
    (fl, fr), (dl, dr) = fun(np.array([x0 - h, x0 + h]))
    assert abs((fr - fl) - h * (dl + dr)) <= 1e-12 * (1.0 + abs(fl))
    assert abs(dr - dl) <= 1e-5 * (1.0 + abs(dl))


# A grid that is not aligned with any join (irrational offset).
GRID = np.linspace(-3.0, 4.0, 7001) + 1e-3 * math.sqrt(2.0)


# --- active force-length ---------------------------------------------------------------------------


def test_active_force_length_is_one_and_maximal_at_optimal_length():
    f, df = active_force_length(1.0)
    assert f == 1.0 and df == 0.0
    l = np.linspace(0.0, 2.0, 2001)  # contains 1.0 exactly
    f, _ = active_force_length(l)
    assert l[np.argmax(f)] == 1.0
    assert np.all(f <= 1.0) and np.all(f > 0.0)


def test_active_force_length_hand_values():
    # fL(L̃) = exp(−(L̃ − 1)² / 0.45): fL(1.5) = exp(−0.25/0.45) = 0.5737534207..., fL(0.5) the same.
    assert active_force_length(1.5)[0] == pytest.approx(0.5737534207374328, rel=1e-14)
    assert active_force_length(0.5)[0] == pytest.approx(0.5737534207374328, rel=1e-14)
    # slope −2 (L̃ − 1)/γ · fL: at 1.5, −(1/0.45) · 0.57375… = −1.27500760…
    assert active_force_length(1.5)[1] == pytest.approx(-0.5737534207374328 / 0.45, rel=1e-14)


def test_active_force_length_slope():
    assert_slope_matches(active_force_length, GRID)


def test_active_force_length_extreme_inputs_are_finite():
    f, df = active_force_length(np.array([-np.inf, -1e300, -50.0, 50.0, 1e300, np.inf]))
    assert np.all(np.isfinite(f)) and np.all(f > 0.0) and np.all(df == 0.0)


# --- force-velocity --------------------------------------------------------------------------------


def test_force_velocity_is_one_at_rest_and_c1_there():
    f, df = force_velocity(0.0)
    assert f == 1.0
    assert df == pytest.approx(1.0 + 1.0 / hill.FV_CONCENTRIC_CURVATURE)  # 5
    for x0 in FV_JOINS:
        assert_c1_at(force_velocity, x0)


def test_force_velocity_monotone_bounded_and_non_negative():
    v = np.linspace(-3.0, 50.0, 53001)
    f, df = force_velocity(v)
    assert np.all(np.diff(f) >= 0.0)
    assert np.all(np.diff(f[v > V0]) > 0.0)  # strictly increasing once the toe has started
    assert np.all(df >= 0.0)
    assert np.all(f >= 0.0) and np.all(f < hill.FV_ECCENTRIC_PLATEAU)
    assert np.all(f[v <= V0] == 0.0)


def test_force_velocity_goes_to_zero_at_max_shortening():
    # The hyperbola is 0 at Ṽ = −1; the C¹ toe that replaces it below Ṽ = −0.95 leaves
    # 1.1302806712962952 · (−1 + 1.046)² = 0.0023916739 there and reaches zero at Ṽ = −1.046.
    assert V0 == pytest.approx(-1.046, abs=1e-12)
    assert force_velocity(-1.0)[0] == pytest.approx(1.1302806712962952 * 0.046**2, rel=1e-12)
    assert force_velocity(-1.0)[0] < 0.0025
    assert force_velocity(-1.05)[0] == 0.0


def test_force_velocity_hand_values():
    # Hill's hyperbola (1 + Ṽ)/(1 − Ṽ/0.25): Ṽ = −0.5 → 0.5/3.
    assert force_velocity(-0.5)[0] == pytest.approx(1.0 / 6.0, rel=1e-14)
    # Eccentric: 1.8 − 0.8·c/(Ṽ + c), c = 0.8/5 = 0.16: Ṽ = 1 → 1.8 − 0.128/1.16 = 1.6896551724…
    assert force_velocity(1.0)[0] == pytest.approx(1.8 - 0.128 / 1.16, rel=1e-14)
    # Plateau F_len = 1.8 for fast lengthening, approached from below.
    assert force_velocity(1e9)[0] == pytest.approx(1.8, abs=1e-9)


def test_force_velocity_matches_the_hill_hyperbola_exactly_in_the_concentric_range():
    v = np.linspace(hill.FV_TOE_FROM, 0.0, 101)
    np.testing.assert_allclose(force_velocity(v)[0], (1.0 + v) / (1.0 - v / 0.25), rtol=1e-14, atol=1e-16)


def test_force_velocity_slope():
    assert_slope_matches(force_velocity, away_from(GRID, FV_JOINS))


def test_force_velocity_extreme_inputs_are_finite():
    f, df = force_velocity(np.array([-np.inf, -1e300, 1e300, np.inf]))
    np.testing.assert_array_equal(f, [0.0, 0.0, 1.8, 1.8])
    np.testing.assert_array_equal(df, 0.0)


# --- passive force-length --------------------------------------------------------------------------


def test_passive_force_length_zero_below_onset_and_strictly_increasing_above():
    l = np.linspace(-2.0, 1.0, 301)
    f, df = passive_force_length(l)
    np.testing.assert_array_equal(f, 0.0)
    np.testing.assert_array_equal(df, 0.0)
    l = np.linspace(1.0 + 1e-3, 4.0, 3000)
    f, df = passive_force_length(l)
    assert np.all(np.diff(f) > 0.0) and np.all(df > 0.0) and np.all(f > 0.0)
    for x0 in PE_JOINS:
        assert_c1_at(passive_force_length, x0)


def test_passive_force_length_hand_values():
    # fPE = (e^{s x} − 1 − s x)/(e^5 − 6), s = 5/0.6, x = L̃ − 1.
    # L̃ = 1.3: s x = 2.5 → (e^2.5 − 3.5)/(e^5 − 6) = 8.682493960703473/142.4131591025766 = 0.060966936…
    assert passive_force_length(1.3)[0] == pytest.approx(
        (math.exp(2.5) - 3.5) / (math.exp(5.0) - 6.0), rel=1e-13
    )
    assert passive_force_length(1.3)[0] == pytest.approx(0.0609669360, rel=1e-9)
    # Reaches F0 at the strain ε0 = 0.6, like Thelen's curve.
    assert passive_force_length(1.6)[0] == pytest.approx(1.0, rel=1e-14)
    # Beyond L̃ = 2 it follows its tangent there.
    f2, d2 = passive_force_length(2.0)
    assert passive_force_length(3.0)[0] == pytest.approx(f2 + d2, rel=1e-14)


def test_passive_force_length_slope():
    assert_slope_matches(passive_force_length, away_from(GRID, PE_JOINS))


# --- parameters ------------------------------------------------------------------------------------


def params_example(**overrides):
    kw = dict(
        max_isometric_force_N=[400.0, 1200.0, 250.0],
        optimal_fibre_length_m=[0.10, 0.15, 0.08],
        tendon_slack_length_m=[0.05, 0.02, 0.10],
        pennation_rad=[0.0, 0.3, 0.1],
    )
    kw.update(overrides)
    return HillParameters(**kw)


def test_parameters_are_read_only_arrays_and_velocity_broadcasts():
    p = params_example()
    assert p.n_bundles == 3
    np.testing.assert_array_equal(p.max_contraction_velocity_L0_per_s, 10.0)
    assert p.max_contraction_velocity_L0_per_s.shape == (3,)
    with pytest.raises(ValueError):
        p.optimal_fibre_length_m[0] = 1.0


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("max_isometric_force_N", [400.0, -1.0, 250.0], r"max_isometric_force_N must be > 0 N; bundle\(s\) \[1\]"),
        ("optimal_fibre_length_m", [0.1, 0.15], r"optimal_fibre_length_m has 2 values"),
        ("tendon_slack_length_m", [0.05, np.nan, 0.1], r"tendon_slack_length_m is not finite at bundle\(s\) \[1\]"),
        ("pennation_rad", [0.0, 0.3, 2.0], r"pennation_rad must be in \[0, pi/2\) rad; bundle\(s\) \[2\]"),
        ("max_contraction_velocity_L0_per_s", 0.0, r"max_contraction_velocity_L0_per_s must be > 0"),
    ],
)
def test_bad_parameters_raise_an_error_naming_field_and_bundle(field, value, message):
    with pytest.raises(HillError, match=message):
        params_example(**{field: value})


# --- fibre state and force parts -------------------------------------------------------------------


def test_normalised_fibre_state_by_hand():
    p = params_example()
    l_norm, v_norm = normalised_fibre_state(p, [0.15, 0.17, 0.18], [0.5, -0.3, 0.0])
    c = math.cos(0.3)
    np.testing.assert_allclose(l_norm, [1.0, 0.15 / (0.15 * c), (0.18 - 0.10) / (0.08 * math.cos(0.1))], rtol=1e-14)
    np.testing.assert_allclose(v_norm, [0.5 / (10 * 0.10), -0.3 / (10 * 0.15 * c), 0.0], rtol=1e-14)


def test_force_parts_by_hand_at_optimal_length_and_rest():
    # At L̃ = 1, Ṽ = 0: active = F0 cos α0, passive = 0.
    p = params_example()
    lengths = p.tendon_slack_length_m + p.optimal_fibre_length_m * np.cos(p.pennation_rad)
    active, passive = force_parts(p, lengths, np.zeros(3))
    np.testing.assert_allclose(active, [400.0, 1200.0 * math.cos(0.3), 250.0 * math.cos(0.1)], rtol=1e-14)
    np.testing.assert_allclose(passive, 0.0, atol=1e-20)  # L̃ = 1 up to rounding, where fPE ~ x²


def test_zero_pennation_is_paper_000_eq_3():
    # F = a F_L F_V / F0 + F_PE with F_L = F0 fL: no cos factor, fibre length L_mt − L_s.
    p = params_example(pennation_rad=[0.0, 0.0, 0.0])
    L, V = np.array([0.17, 0.20, 0.17]), np.array([0.1, -0.2, 0.0])
    active, passive = force_parts(p, L, V)
    l_norm = (L - p.tendon_slack_length_m) / p.optimal_fibre_length_m
    v_norm = V / (10.0 * p.optimal_fibre_length_m)
    f0 = p.max_isometric_force_N
    np.testing.assert_allclose(active, f0 * active_force_length(l_norm)[0] * force_velocity(v_norm)[0], rtol=1e-14)
    np.testing.assert_allclose(passive, f0 * passive_force_length(l_norm)[0], rtol=1e-14)


def test_force_parts_broadcast_over_frames():
    p = params_example()
    rng = np.random.default_rng(7)
    L = 0.15 + 0.05 * rng.standard_normal((5, 3))
    V = 0.2 * rng.standard_normal((5, 3))
    active, passive = force_parts(p, L, V)
    assert active.shape == passive.shape == (5, 3)
    for k in range(5):
        a_k, p_k = force_parts(p, L[k], V[k])
        np.testing.assert_array_equal(active[k], a_k)
        np.testing.assert_array_equal(passive[k], p_k)


def test_force_parts_reject_bad_kinematics():
    p = params_example()
    with pytest.raises(HillError, match=r"length_m is not finite at index \(1, 2\)"):
        force_parts(p, [[0.1, 0.1, 0.1], [0.1, 0.1, np.nan]], np.zeros(3))
    with pytest.raises(HillError, match=r"velocity_m_s must have shape \(\.\.\., 3\)"):
        force_parts(p, np.full(3, 0.1), np.zeros(4))


def test_force_parts_derivatives_match_finite_differences():
    # Steps of 1e-7 m and 1e-7 m/s: relative steps of ~1e-6 on L̃ and Ṽ (L0 ≥ 0.08 m, v_max L0 ≥ 0.8 m/s).
    p = params_example()
    rng = np.random.default_rng(11)
    L = p.tendon_slack_length_m + p.optimal_fibre_length_m * rng.uniform(0.5, 1.9, (40, 3))
    V = rng.uniform(-0.8, 0.8, (40, 3))
    da_dl, da_dv, dp_dl = force_parts_derivatives(p, L, V)
    h = 1e-7
    a_p, p_p = force_parts(p, L + h, V)
    a_m, p_m = force_parts(p, L - h, V)
    fd_da_dl, fd_dp_dl = (a_p - a_m) / (2 * h), (p_p - p_m) / (2 * h)
    fd_da_dv = (force_parts(p, L, V + h)[0] - force_parts(p, L, V - h)[0]) / (2 * h)
    # Forces up to ~2e3 N: rounding 2ε·2e3/1e-7 ≈ 1e-5 N/m; truncation h²·|F'''|/6 < 1e-6 N/m.
    # Points within 2h of a join (f'' jumps) would be O(h) off; none fall there with these draws.
    for name, x, fd in (("dA/dL", da_dl, fd_da_dl), ("dA/dV", da_dv, fd_da_dv), ("dP/dL", dp_dl, fd_dp_dl)):
        np.testing.assert_allclose(x, fd, rtol=1e-6, atol=1e-4, err_msg=name)


# --- property-based: the QP's two coefficients ---------------------------------------------------

finite = dict(allow_nan=False, allow_infinity=False)


def _reference_force(a, f0, l0, ls, pen, vmax, L, V):
    """Slow, obvious scalar implementation of the formulas of docs/hill.md."""
    c = math.cos(pen)
    l = (L - ls) / (l0 * c)
    v = V / (vmax * l0 * c)
    x = min(max(l - 1.0, -10.0), 10.0)
    fl = math.exp(-x * x / 0.45)
    if v > 0.0:
        fv = 1.8 - 0.8 * 0.16 / (v + 0.16)
    elif v >= -0.95:
        fv = (1.0 + v) / (1.0 - v / 0.25)
    elif v > -1.046:
        fv = hill._FV_TOE_GAIN * (v + 1.046) ** 2
    else:
        fv = 0.0
    s, den = 5.0 / 0.6, math.exp(5.0) - 6.0
    xp = min(max(l - 1.0, 0.0), 1.0)
    fpe = (math.expm1(s * xp) - s * xp) / den + s * math.expm1(s * xp) / den * max(l - 2.0, 0.0)
    return a * f0 * fl * fv * c + f0 * fpe * c


@settings(max_examples=300, deadline=None)
@given(
    a=st.floats(0.0, 1.0, **finite),
    f0=st.floats(1.0, 1e4, **finite),
    l0=st.floats(0.005, 0.5, **finite),
    ls=st.floats(0.0, 0.5, **finite),
    pen=st.floats(0.0, 0.5, **finite),
    vmax=st.floats(1.0, 20.0, **finite),
    L=st.floats(-1.0, 2.0, **finite),
    V=st.floats(-1e3, 1e3, **finite),
)
def test_force_parts_finite_non_negative_and_linear_in_activation(a, f0, l0, ls, pen, vmax, L, V):
    p = HillParameters(
        max_isometric_force_N=[f0],
        optimal_fibre_length_m=[l0],
        tendon_slack_length_m=[ls],
        pennation_rad=[pen],
        max_contraction_velocity_L0_per_s=vmax,
    )
    active, passive = force_parts(p, [L], [V])
    assert np.isfinite(active[0]) and np.isfinite(passive[0])
    assert active[0] >= 0.0 and passive[0] >= 0.0
    ref = _reference_force(a, f0, l0, ls, pen, vmax, L, V)
    assert a * active[0] + passive[0] == pytest.approx(ref, rel=1e-11, abs=1e-9)
    for d in force_parts_derivatives(p, [L], [V]):
        assert np.isfinite(d[0])


# --- the compiled force_parts (finite float arrays) ------------------------------------------------


def _agree(compiled, reference, f0):
    """The kernel does the numpy code's operations in its order; only libm's exp and expm1 may differ from
    numpy's by an ulp, which the passive curve's e^x − 1 − x cancellation can raise to 1e-13 relative."""
    np.testing.assert_allclose(compiled[0], reference[0], rtol=2e-15, atol=0)
    np.testing.assert_allclose(compiled[1], reference[1], rtol=2e-15, atol=1e-15 * np.max(f0))


@pytest.mark.parametrize("shape", [(3,), (4, 3), (2, 5, 3)])
def test_compiled_force_parts_equal_the_curve_functions(shape):
    """Float arrays go to the compiled kernel (shoulder/kernels/csrc/hill.c); lists take the validating path through
    the curve functions. Both must give the same numbers on every branch of every curve: lengths below
    slack, below and above optimal, on the passive curve's linear part (L̃ > 2), and velocities on the toe,
    the concentric and the eccentric hyperbolas."""
    p = params_example()
    rng = np.random.default_rng(3)
    scale = p.optimal_fibre_length_m * np.cos(p.pennation_rad)
    for spread in (0.01, 0.3, 1.5):
        l_norm = 1.0 + spread * rng.standard_normal(shape)
        v_norm = spread * rng.standard_normal(shape)
        L = p.tendon_slack_length_m + scale * l_norm
        V = p.max_contraction_velocity_L0_per_s * scale * v_norm
        compiled = hill.force_parts_compiled(p, L, V)  # (the kernel itself: force_parts would fall back to the curves on None)
        assert compiled is not None and all(f.shape == shape for f in compiled)
        for f, g in zip(force_parts(p, L, V), compiled):
            np.testing.assert_array_equal(f, g)  # float arrays go to the kernel
        _agree(compiled, hill.force_parts_reference(p, L.tolist(), V.tolist()), p.max_isometric_force_N)
    # Every branch, and the points where they meet: L̃ − 1 < −10 (clipped), L̃ = 1, L̃_lin = 2 and beyond;
    # Ṽ on the toe and at its two ends, Ṽ = 0 (fV exactly 1) and a fast lengthening.
    n = 9
    p1 = params_example(max_isometric_force_N=[400.0] * n, optimal_fibre_length_m=[0.1] * n,
                        tendon_slack_length_m=[0.05] * n, pennation_rad=[0.2] * n)
    s1 = 0.1 * math.cos(0.2)
    l_norm = np.array([-12.0, -3.0, 0.5, 1.0, 1.3, 1.999, 2.0, 2.5, 1.0])
    for v_norm in (np.array([hill.FV_TOE_FROM, -0.9, -0.5, 0.0, 0.0, 0.4, 50.0, 0.0, 1e-12]),
                   np.array([-2.0, hill._FV_TOE_ZERO, -1.0, -0.99, hill.FV_TOE_FROM - 1e-9, 0.0, 0.1, 0.2, 0.3])):
        L, V = 0.05 + s1 * l_norm, 10.0 * s1 * v_norm
        active, passive = hill.force_parts_compiled(p1, L, V)
        _agree((active, passive), hill.force_parts_reference(p1, L.tolist(), V.tolist()), p1.max_isometric_force_N)
    assert active[1] == 0.0 and passive[:4].tolist() == [0.0] * 4  # on the toe's zero; no passive force up to L̃ = 1


def test_compiled_force_parts_survive_pickling():
    """The kernel is not part of the Hill parameters (its pointers are this process's): a pickled copy is plain
    data, makes its own kernel, gives the same forces, and the cache lets go of a kernel with its parameters."""
    import pickle

    p = params_example()
    L, V = p.tendon_slack_length_m + 0.9 * p.optimal_fibre_length_m, np.full(3, 0.01)
    before = force_parts(p, L, V)  # (the kernel is made and cached for p)
    assert set(vars(p)) == {f.name for f in dataclasses.fields(p)}  # no hidden state on the frozen dataclass
    again = pickle.loads(pickle.dumps(p))  # a fresh object: its kernel is made anew
    for a, b in zip(force_parts(again, L, V), before):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="need one shape"):
        hill.force_parts_compiled(p, np.tile(L, (2, 1)), V)  # the kernel itself checks shapes: it must not read past V


def test_compiled_force_parts_still_reject_non_finite_arrays():
    p = params_example()
    for bad in (np.nan, np.inf, -np.inf):
        L = np.full(3, 0.15)
        L[1] = bad
        with pytest.raises(HillError, match="not finite"):
            force_parts(p, L, np.zeros(3))
        with pytest.raises(HillError, match="not finite"):
            force_parts(p, np.full(3, 0.15), L - 0.15)


def test_eccentric_branch_is_exactly_one_at_rest_and_the_plateau_at_infinity():
    """fV = 1 + (F_len − 1)(1 − c/w) is exactly 1 at Ṽ = 0 and exactly F_len at Ṽ = ∞."""
    f, _ = force_velocity(np.array([0.0, np.inf]))
    assert f[0] == 1.0 and f[1] == hill.FV_ECCENTRIC_PLATEAU
