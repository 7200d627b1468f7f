"""The glenohumeral joint with clearance: a Hertz contact law between two spheres.

Quental et al. (2016), eqs. 1-2: with d = r_H − r_S the displacement of the humeral
head's centre from the centre of the glenoid sphere and δ = |d| − c the
penetration beyond the radial clearance c,

    F_N = 0 for δ ≤ 0,   F_N = K δⁿ for δ > 0,

acting on the humerus along −d/|d|: the force passes through both centres
(frictionless sphere in sphere), so it has no moment about them.
K = 500 N/mm^1.5 = 500·1000^1.5 N/m^1.5 and n = 1.5 (Quental et al. 2016, after
Flores and Lankarani), c = 1.7 mm, head radius 25 mm.

References
----------
Quental C, Folgado J, Ambrósio J, Monteiro J. A new shoulder model with a
biologically inspired glenohumeral joint. Med Eng Phys 38(9):969-977, 2016.
Flores P, Lankarani HM. Spatial rigid-multibody systems with lubricated spherical
clearance joints: modeling and simulation. Nonlinear Dyn 60:99-114, 2010.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class HertzContact:
    """Parameters of the GH clearance law (SI units inside; the defaults are those of Quental et al. 2016)."""

    head_radius_m: float = 0.025
    clearance_m: float = 0.0017
    stiffness: float = 500.0 * 1000.0**1.5
    """K in N/m^n (500 N/mm^1.5 by default)."""
    exponent: float = 1.5

    def __post_init__(self):
        for name in ("head_radius_m", "clearance_m", "stiffness", "exponent"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"HertzContact.{name}={value!r}: must be a positive number")
        if self.exponent < 1.0:
            raise ValueError(f"HertzContact.exponent={self.exponent!r}: must be at least 1 (below, the stiffness is infinite at first contact)")

    @classmethod
    def from_mm(cls, *, head_radius_mm=25.0, clearance_mm=1.7, stiffness_N_per_mm_n=500.0, exponent=1.5) -> "HertzContact":
        """The law from millimetre units, as papers give it: K in N/mm^n."""
        return cls(
            head_radius_m=head_radius_mm * 1e-3,
            clearance_m=clearance_mm * 1e-3,
            stiffness=stiffness_N_per_mm_n * 1000.0**exponent,
            exponent=exponent,
        )

    def force(self, d) -> tuple[np.ndarray, np.ndarray]:
        """Contact force on the humerus and its derivative.

        Parameters
        ----------
        d : array_like, shape (3,)
            Head-centre displacement from the glenoid centre, m.

        Returns
        -------
        f : ndarray, shape (3,)
            Force on the humerus, N: −K δⁿ d/|d| when δ > 0, else 0.
        K_c : ndarray, shape (3, 3)
            ∂f/∂d, N/m: −K [n δⁿ⁻¹ d̂ d̂ᵀ + δⁿ (I − d̂ d̂ᵀ)/|d|] when δ > 0, else 0.
        """
        x, y, z = np.asarray(d, float).tolist()  # three floats: scalar arithmetic beats numpy on 3-vectors
        r = math.sqrt(x * x + y * y + z * z)
        delta = r - self.clearance_m
        if delta <= 0.0:
            return np.zeros(3), np.zeros((3, 3))
        k, n = self.stiffness, self.exponent
        ux, uy, uz = x / r, y / r, z / r
        power = delta**n
        s = -k * power  # f = s u
        # K_c = −K [n δⁿ⁻¹ u uᵀ + δⁿ (I − u uᵀ)/|d|] = a u uᵀ + c I
        a = -k * (n * delta ** (n - 1.0) - power / r)
        c = -k * power / r
        K_c = np.array([
            [a * ux * ux + c, a * ux * uy, a * ux * uz],
            [a * uy * ux, a * uy * uy + c, a * uy * uz],
            [a * uz * ux, a * uz * uy, a * uz * uz + c],
        ])
        return np.array([s * ux, s * uy, s * uz]), K_c

    def displacement_for(self, f) -> np.ndarray:
        """The inverse law: where the head sits when the contact pushes it with force ``f`` (3,), N.

        |d| = c + (|f|/K)^(1/n), along −f/|f|. A zero force gives d = 0 (no contact).
        """
        f = np.asarray(f, float)
        magnitude = float(np.linalg.norm(f))
        if magnitude == 0.0:
            return np.zeros(3)
        return -(f / magnitude) * (self.clearance_m + (magnitude / self.stiffness) ** (1.0 / self.exponent))
