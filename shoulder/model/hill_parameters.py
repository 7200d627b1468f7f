"""The per-bundle parameters of the Hill muscle model, as data: :class:`HillParameters`.

The curves and forces they enter are in :mod:`shoulder.muscles.hill`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from shoulder.errors import HillError

DEFAULT_MAX_CONTRACTION_VELOCITY_L0_PER_S = 10.0
"""v_max, optimal fibre lengths per second (Zajac 1989; OpenSim ``max_contraction_velocity`` default)."""


def _bundle_array(name, value, nb=None):
    a = np.array(value, dtype=float)
    if a.ndim == 0 and nb is not None:
        a = np.full(nb, float(a))
    if a.ndim != 1 or a.size == 0:
        raise HillError(f"HillParameters.{name} must be a non-empty 1-D array, one value per bundle; got shape {a.shape}.")
    if nb is not None and a.size != nb:
        raise HillError(f"HillParameters.{name} has {a.size} values, max_isometric_force_N has {nb}: give one per bundle.")
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        raise HillError(f"HillParameters.{name} is not finite at bundle(s) {bad[:10].tolist()}.")
    a.setflags(write=False)
    return a


def _require(name, a, ok, what):
    bad = np.flatnonzero(~ok)
    if bad.size:
        raise HillError(
            f"HillParameters.{name} must be {what}; bundle(s) {bad[:10].tolist()} have {a[bad[:10]].tolist()}."
        )


@dataclass(frozen=True, eq=False)
class HillParameters:
    """Per-bundle parameters of the Hill model; constant during a study.

    Every field is keyword-only and stored as a read-only float array of shape (nb,).

    Parameters
    ----------
    max_isometric_force_N : array_like, shape (nb,)
        F0, newtons, > 0.
    optimal_fibre_length_m : array_like, shape (nb,)
        L0, metres, > 0.
    tendon_slack_length_m : array_like, shape (nb,)
        L_s, metres, ≥ 0.
    pennation_rad : array_like, shape (nb,)
        α0, pennation angle at optimal fibre length, radians, in [0, π/2).
        Zero reproduces eq. 3 of Quental et al. (2016), which has no pennation term.
    max_contraction_velocity_L0_per_s : float or array_like, shape (nb,)
        v_max, optimal fibre lengths per second, > 0;
        default :data:`DEFAULT_MAX_CONTRACTION_VELOCITY_L0_PER_S`.

    Raises
    ------
    HillError
        A field of the wrong shape, not finite, or out of its range; the message
        names the field and the bundle indices.
    """

    max_isometric_force_N: np.ndarray = field(kw_only=True)
    optimal_fibre_length_m: np.ndarray = field(kw_only=True)
    tendon_slack_length_m: np.ndarray = field(kw_only=True)
    pennation_rad: np.ndarray = field(kw_only=True)
    max_contraction_velocity_L0_per_s: np.ndarray = field(
        kw_only=True, default=DEFAULT_MAX_CONTRACTION_VELOCITY_L0_PER_S
    )

    def __post_init__(self):
        f0 = _bundle_array("max_isometric_force_N", self.max_isometric_force_N)
        nb = f0.size
        l0 = _bundle_array("optimal_fibre_length_m", self.optimal_fibre_length_m, nb)
        ls = _bundle_array("tendon_slack_length_m", self.tendon_slack_length_m, nb)
        pen = _bundle_array("pennation_rad", self.pennation_rad, nb)
        vmax = _bundle_array("max_contraction_velocity_L0_per_s", self.max_contraction_velocity_L0_per_s, nb)
        _require("max_isometric_force_N", f0, f0 > 0, "> 0 N")
        _require("optimal_fibre_length_m", l0, l0 > 0, "> 0 m")
        _require("tendon_slack_length_m", ls, ls >= 0, ">= 0 m")
        _require("pennation_rad", pen, (pen >= 0) & (pen < 0.5 * np.pi), "in [0, pi/2) rad")
        _require("max_contraction_velocity_L0_per_s", vmax, vmax > 0, "> 0 L0/s")
        for name, a in (
            ("max_isometric_force_N", f0),
            ("optimal_fibre_length_m", l0),
            ("tendon_slack_length_m", ls),
            ("pennation_rad", pen),
            ("max_contraction_velocity_L0_per_s", vmax),
        ):
            object.__setattr__(self, name, a)

    @property
    def n_bundles(self) -> int:
        """nb, the number of bundles."""
        return self.max_isometric_force_N.size
