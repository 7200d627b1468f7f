"""Hill-type muscle force with a rigid tendon (Quental et al. 2016, eq. 3).

The force that bundle m transmits along its path is

    F = a · F0 · fL(L̃) · fV(Ṽ) · cos α0  +  F0 · fPE(L̃) · cos α0,

with the activation a in [0, 1]. It is linear in a, which is what load sharing
needs: :func:`force_parts` returns the two coefficients, ``active_N`` (the force
at a = 1 minus the passive part) and ``passive_N``, so that
``F(a) = a * active_N + passive_N``.

Fibre state, rigid tendon, constant pennation angle α0:

    L_f = (L_mt − L_s) / cos α0,   L̃ = L_f / L0,
    L̇_f = L̇_mt / cos α0,          Ṽ = L̇_f / (v_max · L0),

with L_mt the musculotendon path length, L_s the tendon slack length, L0 the
optimal fibre length and v_max the maximum contraction velocity in optimal
lengths per second. Lengthening is positive: Ṽ > 0 stretches the fibre, Ṽ = −1
is the maximum shortening velocity. Pass zero pennation angles to get paper
000's eq. 3 literally (it has no pennation term).

The curves (formulas, constants, sources and what could be verified are in
docs/hill.md):

* active force-length, a Gaussian (Thelen 2003): fL = exp(−(L̃ − 1)² / γ), γ = 0.45;
* force-velocity: Hill's hyperbola (1 + Ṽ) / (1 − Ṽ/A_f), A_f = 0.25, for shortening;
  a hyperbola rising to the eccentric plateau F_len = 1.8 for lengthening, its
  slope at Ṽ = 0 matched to the concentric one so that fV is C¹; a quadratic toe
  that brings fV to zero, with zero slope, just past Ṽ = −1;
* passive force-length: Thelen's exponential with its tangent at the onset
  L̃ = 1 subtracted, fPE = (e^{k x/ε0} − 1 − k x/ε0) / (e^k − 1 − k), x = L̃ − 1 > 0,
  k = 5, ε0 = 0.6 (so fPE(1 + ε0) = 1, and fPE is C¹ at the onset); linear beyond
  L̃ = 2 so that it never overflows.

Every curve is C¹ and finite for every finite input, and returns its derivative.

References
----------
.. [1] Quental C, Folgado J, Ambrósio J, Monteiro J (2016). A new shoulder model
   with a biologically inspired glenohumeral joint. Med Eng Phys 38:969-977, eq. 3.
.. [2] Thelen DG (2003). Adjustment of muscle mechanics model parameters to
   simulate dynamic contractions in older adults. J Biomech Eng 125:70-77.
.. [3] Hill AV (1938). The heat of shortening and the dynamic constants of
   muscle. Proc R Soc Lond B 126:136-195.
.. [4] Zajac FE (1989). Muscle and tendon: properties, models, scaling, and
   application to biomechanics and motor control. Crit Rev Biomed Eng 17:359-411.
"""

from __future__ import annotations

import numpy as np

from shoulder._util import per_model
from shoulder.errors import HillError
from shoulder.kernels import native
from shoulder.model.hill_parameters import (
    DEFAULT_MAX_CONTRACTION_VELOCITY_L0_PER_S,
    HillParameters,
)

__all__ = [
    "ACTIVE_WIDTH",
    "DEFAULT_MAX_CONTRACTION_VELOCITY_L0_PER_S",
    "FV_CONCENTRIC_CURVATURE",
    "FV_ECCENTRIC_PLATEAU",
    "FV_TOE_FROM",
    "PASSIVE_LINEAR_FROM",
    "PASSIVE_SHAPE",
    "PASSIVE_STRAIN_AT_F0",
    "HillError",
    "HillParameters",
    "active_force_length",
    "force_parts",
    "force_parts_compiled",
    "force_parts_reference",
    "force_parts_derivatives",
    "force_velocity",
    "normalised_fibre_state",
    "passive_force_length",
]


# --- constants of the curves (docs/hill.md, "Parameters") -------------------------------------

ACTIVE_WIDTH = 0.45
"""γ of the Gaussian active force-length curve (Thelen 2003; OpenSim ``KshapeActive``)."""

FV_CONCENTRIC_CURVATURE = 0.25
"""A_f of Hill's hyperbola (Thelen 2003; OpenSim ``Af``)."""

FV_ECCENTRIC_PLATEAU = 1.8
"""F_len, the force-velocity plateau for fast lengthening (Thelen 2003; OpenSim ``Flen``)."""

FV_TOE_FROM = -0.95
"""Ṽ below which the hyperbola is replaced by a quadratic toe that reaches zero with zero slope."""

PASSIVE_SHAPE = 5.0
"""k of the passive exponential (OpenSim ``KshapePassive`` default)."""

PASSIVE_STRAIN_AT_F0 = 0.6
"""ε0, fibre strain at which the passive force equals F0 (Thelen 2003; OpenSim ``FmaxMuscleStrain``)."""

PASSIVE_LINEAR_FROM = 2.0
"""L̃ beyond which the passive curve continues along its tangent (a numerical guard: fPE(2) ≈ 29)."""

_ACTIVE_CLIP = 10.0  # |L̃ − 1| beyond which fL is held at exp(−100/γ) ≈ 1e-97 (slope 0)

# Derived force-velocity constants.
_FV_SLOPE0 = 1.0 + 1.0 / FV_CONCENTRIC_CURVATURE  # dfV/dṼ at Ṽ = 0, both sides
_FV_ECC_C = (FV_ECCENTRIC_PLATEAU - 1.0) / _FV_SLOPE0  # eccentric hyperbola's constant


def _hyperbola(v):
    den = 1.0 - v / FV_CONCENTRIC_CURVATURE
    return (1.0 + v) / den, _FV_SLOPE0 / (den * den)


_h, _dh = _hyperbola(FV_TOE_FROM)
_FV_TOE_ZERO = FV_TOE_FROM - 2.0 * _h / _dh  # Ṽ where the toe reaches zero (≈ −1.046)
_FV_TOE_GAIN = _dh * _dh / (4.0 * _h)  # toe: A (Ṽ − Ṽ_zero)²
del _h, _dh

_PE_S = PASSIVE_SHAPE / PASSIVE_STRAIN_AT_F0
_PE_DEN = np.expm1(PASSIVE_SHAPE) - PASSIVE_SHAPE
_PE_X_LIN = PASSIVE_LINEAR_FROM - 1.0


# --- curves ---------------------------------------------------------------------------------------


def active_force_length(l_norm):
    """Active force-length multiplier fL and its slope.

    fL(L̃) = exp(−(L̃ − 1)² / γ), γ = :data:`ACTIVE_WIDTH`. fL(1) = 1 is its maximum.
    For |L̃ − 1| > 10 the curve is held at its value there (≈ 1e-97) with zero slope.

    Parameters
    ----------
    l_norm : array_like, shape (...)
        Normalised fibre length L̃ = L_f / L0, dimensionless.

    Returns
    -------
    f : ndarray, shape (...)
        fL, dimensionless, in (0, 1].
    df_dl : ndarray, shape (...)
        dfL/dL̃, dimensionless.

    References
    ----------
    .. [1] Thelen DG (2003). J Biomech Eng 125:70-77 (as implemented in OpenSim's Thelen2003Muscle).
    """
    l_norm = np.asarray(l_norm, dtype=float)
    x = np.clip(l_norm - 1.0, -_ACTIVE_CLIP, _ACTIVE_CLIP)
    f = np.exp(-(x * x) / ACTIVE_WIDTH)
    df = np.where(np.abs(l_norm - 1.0) < _ACTIVE_CLIP, -2.0 * x / ACTIVE_WIDTH * f, 0.0)
    return f, df


def force_velocity(v_norm):
    """Force-velocity multiplier fV and its slope (lengthening positive).

    * Ṽ ≥ 0 (lengthening): fV = F_len − (F_len − 1)·c / (Ṽ + c), c = (F_len − 1) / (1 + 1/A_f),
      rising from 1 to the plateau F_len = :data:`FV_ECCENTRIC_PLATEAU`.
    * Ṽ_toe ≤ Ṽ ≤ 0 (shortening): Hill's hyperbola fV = (1 + Ṽ) / (1 − Ṽ/A_f),
      A_f = :data:`FV_CONCENTRIC_CURVATURE`, Ṽ_toe = :data:`FV_TOE_FROM`.
    * Ṽ < Ṽ_toe: a quadratic toe A (Ṽ − Ṽ_0)² joined C¹ to the hyperbola, zero for Ṽ ≤ Ṽ_0 ≈ −1.046.

    fV(0) = 1, both branches have slope 1 + 1/A_f = 5 there, so fV is C¹; fV is
    non-decreasing, strictly increasing for Ṽ > Ṽ_0, and bounded by F_len.

    Parameters
    ----------
    v_norm : array_like, shape (...)
        Normalised fibre velocity Ṽ = L̇_f / (v_max L0), dimensionless; positive lengthening.

    Returns
    -------
    f : ndarray, shape (...)
        fV, dimensionless, in [0, F_len).
    df_dv : ndarray, shape (...)
        dfV/dṼ, dimensionless.

    References
    ----------
    .. [1] Hill AV (1938). Proc R Soc Lond B 126:136-195.
    .. [2] Thelen DG (2003). J Biomech Eng 125:70-77, eqs. 6-7 (concentric branch, A_f, F_len;
       the eccentric branch here has half Thelen's slope at Ṽ = 0, see docs/hill.md).
    """
    v = np.asarray(v_norm, dtype=float)
    f_con, d_con = _hyperbola(np.clip(v, FV_TOE_FROM, 0.0))
    u = np.clip(v, _FV_TOE_ZERO, FV_TOE_FROM) - _FV_TOE_ZERO
    f_toe, d_toe = _FV_TOE_GAIN * u * u, 2.0 * _FV_TOE_GAIN * u
    w = np.clip(v, 0.0, None) + _FV_ECC_C
    rise = FV_ECCENTRIC_PLATEAU - 1.0
    # F_len − rise·c/w written as 1 + rise·(1 − c/w): exactly 1 at Ṽ = 0 (force_parts' fast path multiplies
    # the two branches) and F_len at Ṽ = ∞. Not w*w in the slope: no overflow for huge Ṽ.
    f_ecc, d_ecc = 1.0 + rise * (1.0 - _FV_ECC_C / w), rise * _FV_ECC_C / w / w
    eccentric, concentric = v > 0.0, v >= FV_TOE_FROM
    f = np.where(eccentric, f_ecc, np.where(concentric, f_con, f_toe))
    df = np.where(eccentric, d_ecc, np.where(concentric, d_con, d_toe))
    return f, df


def passive_force_length(l_norm):
    """Passive force-length multiplier fPE and its slope.

    With x = L̃ − 1, s = k/ε0 (k = :data:`PASSIVE_SHAPE`, ε0 = :data:`PASSIVE_STRAIN_AT_F0`):
    fPE = 0 for x ≤ 0, fPE = (e^{s x} − 1 − s x) / (e^k − 1 − k) for 0 < x ≤ L̃_lin − 1,
    and the tangent line beyond L̃_lin = :data:`PASSIVE_LINEAR_FROM`. fPE(1 + ε0) = 1;
    value and slope are zero at the onset L̃ = 1, so fPE is C¹ everywhere.

    Parameters
    ----------
    l_norm : array_like, shape (...)
        Normalised fibre length L̃, dimensionless.

    Returns
    -------
    f : ndarray, shape (...)
        fPE, dimensionless, ≥ 0.
    df_dl : ndarray, shape (...)
        dfPE/dL̃, dimensionless, ≥ 0.

    References
    ----------
    .. [1] Thelen DG (2003). J Biomech Eng 125:70-77 (the exponential, as implemented in
       OpenSim's Thelen2003Muscle; the subtracted tangent is this toolkit's change, see docs/hill.md).
    """
    x = np.asarray(l_norm, dtype=float) - 1.0
    xs = np.clip(x, 0.0, _PE_X_LIN)
    sx = _PE_S * xs
    f = (np.expm1(sx) - sx) / _PE_DEN
    df = _PE_S * np.expm1(sx) / _PE_DEN
    f = f + df * np.clip(x - _PE_X_LIN, 0.0, None)
    return f, df


# --- parameters and forces -----------------------------------------------------------------------


def _make_kernel(params: HillParameters):
    """The compiled :func:`force_parts` of these parameters (``shoulder.kernels.native.HillKernel``); None when the
    compiled kernels are not available (:func:`shoulder.kernels.native.available`)."""
    if not native.available():
        return None
    fibre_scale = params.optimal_fibre_length_m * np.cos(params.pennation_rad)
    constants = native.hill_constants(
        ACTIVE_WIDTH=ACTIVE_WIDTH, ACTIVE_CLIP=_ACTIVE_CLIP, FV_CURVATURE=FV_CONCENTRIC_CURVATURE,
        FV_PLATEAU=FV_ECCENTRIC_PLATEAU, FV_TOE_FROM=FV_TOE_FROM, FV_TOE_ZERO=_FV_TOE_ZERO, FV_TOE_GAIN=_FV_TOE_GAIN,
        FV_ECC_C=_FV_ECC_C, PE_S=_PE_S, PE_DEN=_PE_DEN, PE_X_LIN=_PE_X_LIN,
    )  # fmt: skip
    return native.HillKernel(
        fibre_scale, params.max_contraction_velocity_L0_per_s * fibre_scale,
        params.max_isometric_force_N * np.cos(params.pennation_rad), params.tendon_slack_length_m, constants,
    )  # fmt: skip


_kernel = per_model(_make_kernel)
"""The kernel of a parameter set, made on first use and kept while the parameters live, not on the frozen
dataclass: the parameters stay plain data (picklable, comparable), and a copy or a forked worker makes its own."""


def force_parts_compiled(params: HillParameters, length_m, velocity_m_s):
    """:func:`force_parts` by the compiled kernel alone: (active, passive) float arrays, or None if an entry is
    not finite (which :func:`force_parts` then reports). The kernel checks the two shapes agree.

    Raises ImportError when the compiled kernels are not available.
    """
    kernel = _kernel(params)
    if kernel is None:
        raise ImportError("the compiled kernels are not available (shoulder.kernels.native.available())")
    return kernel(length_m, velocity_m_s)


def _kinematics(params, length_m, velocity_m_s):
    if not isinstance(params, HillParameters):
        raise HillError(f"params must be a shoulder.muscles.hill.HillParameters, got {type(params).__name__}.")
    nb = params.n_bundles
    out = []
    for name, x in (("length_m", length_m), ("velocity_m_s", velocity_m_s)):
        x = np.asarray(x, dtype=float)
        if x.ndim == 0 or x.shape[-1] != nb:
            raise HillError(f"{name} must have shape (..., {nb}), one value per bundle; got shape {x.shape}.")
        bad = np.argwhere(~np.isfinite(x))
        if bad.size:
            raise HillError(
                f"{name} is not finite at index {tuple(bad[0].tolist())} (last axis = bundle): "
                "check the path lengths and their rates before computing muscle forces."
            )
        out.append(x)
    length_m, velocity_m_s = np.broadcast_arrays(*out)
    return length_m, velocity_m_s


def normalised_fibre_state(params, length_m, velocity_m_s):
    """Normalised fibre length and velocity of a rigid-tendon muscle at a constant pennation angle.

    L̃ = (L_mt − L_s) / (L0 cos α0),  Ṽ = L̇_mt / (v_max L0 cos α0).

    L̃ is negative when the path is shorter than the tendon slack length; the
    curves accept it (fL is tiny there and fPE zero).

    Parameters
    ----------
    params : HillParameters
        nb bundles.
    length_m : array_like, shape (..., nb)
        Musculotendon path lengths L_mt, metres.
    velocity_m_s : array_like, shape (..., nb)
        Their rates L̇_mt, metres per second, positive lengthening.

    Returns
    -------
    l_norm : ndarray, shape (..., nb)
        L̃, dimensionless.
    v_norm : ndarray, shape (..., nb)
        Ṽ, dimensionless; −1 is the maximum shortening velocity.

    Raises
    ------
    HillError
        A wrong shape or a non-finite length or velocity (the message gives its index).
    """
    length_m, velocity_m_s = _kinematics(params, length_m, velocity_m_s)
    fibre_scale = params.optimal_fibre_length_m * np.cos(params.pennation_rad)
    l_norm = (length_m - params.tendon_slack_length_m) / fibre_scale
    v_norm = velocity_m_s / (params.max_contraction_velocity_L0_per_s * fibre_scale)
    return l_norm, v_norm


def force_parts(params, length_m, velocity_m_s):
    """The two coefficients of the muscle force, linear in activation: F(a) = a·active_N + passive_N.

    active_N = F0 fL(L̃) fV(Ṽ) cos α0,  passive_N = F0 fPE(L̃) cos α0,
    both along the musculotendon path. Load sharing builds its QP from them.

    Parameters
    ----------
    params : HillParameters
        nb bundles.
    length_m : array_like, shape (..., nb)
        Musculotendon path lengths L_mt, metres.
    velocity_m_s : array_like, shape (..., nb)
        Their rates L̇_mt, metres per second, positive lengthening.

    Returns
    -------
    active_N : ndarray, shape (..., nb)
        Force at a = 1 minus the passive part, newtons, ≥ 0.
    passive_N : ndarray, shape (..., nb)
        Passive force, newtons, ≥ 0 (zero while L̃ ≤ 1).

    Raises
    ------
    HillError
        A wrong shape or a non-finite length or velocity.

    References
    ----------
    .. [1] Quental C et al. (2016). Med Eng Phys 38:969-977, eq. 3.
    """
    if (
        type(length_m) is np.ndarray
        and type(velocity_m_s) is np.ndarray
        and isinstance(params, HillParameters)
        and length_m.shape == velocity_m_s.shape
        and length_m.shape[-1:] == params.max_isometric_force_N.shape
        and length_m.dtype == velocity_m_s.dtype == np.float64
    ):
        kernel = _kernel(params)
        forces = None if kernel is None else kernel(length_m, velocity_m_s)  # None for a non-finite entry: the checks below name it
        if forces is not None:
            return forces
    return force_parts_reference(params, length_m, velocity_m_s)


def force_parts_reference(params, length_m, velocity_m_s):
    """:func:`force_parts` through the validated inputs and the curve functions: the reference of the
    compiled kernel (``shoulder/kernels/csrc/hill.c``), which float arrays take."""
    l_norm, v_norm = normalised_fibre_state(params, length_m, velocity_m_s)
    f0_along = params.max_isometric_force_N * np.cos(params.pennation_rad)
    fl, _ = active_force_length(l_norm)
    fv, _ = force_velocity(v_norm)
    fpe, _ = passive_force_length(l_norm)
    return f0_along * fl * fv, f0_along * fpe


def force_parts_derivatives(params, length_m, velocity_m_s):
    """Derivatives of :func:`force_parts` with respect to the path length and its rate.

    Parameters
    ----------
    params : HillParameters
        nb bundles.
    length_m : array_like, shape (..., nb)
        Musculotendon path lengths L_mt, metres.
    velocity_m_s : array_like, shape (..., nb)
        Their rates L̇_mt, metres per second, positive lengthening.

    Returns
    -------
    d_active_d_length : ndarray, shape (..., nb)
        ∂active_N/∂L_mt = F0 fL'(L̃) fV(Ṽ) / L0, N/m.
    d_active_d_velocity : ndarray, shape (..., nb)
        ∂active_N/∂L̇_mt = F0 fL(L̃) fV'(Ṽ) / (v_max L0), N·s/m.
    d_passive_d_length : ndarray, shape (..., nb)
        ∂passive_N/∂L_mt = F0 fPE'(L̃) / L0, N/m (∂passive_N/∂L̇_mt is zero).
    """
    l_norm, v_norm = normalised_fibre_state(params, length_m, velocity_m_s)
    f0, l0 = params.max_isometric_force_N, params.optimal_fibre_length_m
    fl, dfl = active_force_length(l_norm)
    fv, dfv = force_velocity(v_norm)
    _, dfpe = passive_force_length(l_norm)
    # cos α0 of the force cancels the 1/cos α0 of dL̃/dL_mt and dṼ/dL̇_mt.
    return (
        f0 * dfl * fv / l0,
        f0 * fl * dfv / (params.max_contraction_velocity_L0_per_s * l0),
        f0 * dfpe / l0,
    )
