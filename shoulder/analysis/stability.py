"""GH stability: of single joint loads (the Anglin test) and of solved motions, per frame.

The geometry (the cap, its rim angle, the stability ratio of a force) is in
:mod:`shoulder.joint.glenoid`; the cartilage model in :mod:`shoulder.joint.cartilage`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from shoulder.errors import GeometryError
from shoulder.joint.cartilage import CapMesh, CartilageLayers, cap_mesh, contact_pressure
from shoulder.joint.glenoid import NATIVE, GlenoidCap, JointGeometry, stability

__all__ = ["StabilityTest", "cartilage_stability_limit", "stability_for_results", "stability_test"]


@dataclass(frozen=True)
class StabilityTest:
    """Result of :func:`stability_test` (forces in N, angles in rad, vectors in the scapula ISB frame)."""

    stable: bool
    limit_N: float
    normal_N: float
    transverse_N: float
    direction: np.ndarray  # (3,) unit transverse direction, projected on the glenoid plane
    azimuth_rad: float
    rim_angle_rad: float
    ratio: float
    resultant_N: np.ndarray  # (3,) the applied load on the humeral head
    cap: GlenoidCap

    def __str__(self) -> str:
        verdict = "stable" if self.stable else "unstable (the head leaves the glenoid)"
        return (
            f"{self.normal_N:.0f} N along the axis + {self.transverse_N:.0f} N toward azimuth {np.rad2deg(self.azimuth_rad):.0f}°: "
            f"{verdict}; rim angle {np.rad2deg(self.rim_angle_rad):.1f}°, stability ratio {self.ratio:.3f}, "
            f"largest stable transverse force {self.limit_N:.0f} N"
        )


def stability_test(
    normal_N: float = 750.0,
    transverse_N: float = 430.0,
    direction=(0.0, -1.0, 0.0),
    *,
    cap: GlenoidCap | None = None,
    cartilage: bool = True,
    geometry: JointGeometry | None = None,
) -> StabilityTest:
    """The stability test of Anglin et al. (2001) as run by Forcades Pujol (2014): a normal load plus a transverse one.

    ``normal_N`` presses the head into the glenoid along the line between the centres (the
    glenoid axis n), ``transverse_N`` pushes it along ``direction``, a vector in the scapula's
    ISB frame (inferior is (0, −1, 0), posterior is (−1, 0, 0)); its component along n is
    removed. For a frictionless sphere in a spherical cap the load is carried while the
    resultant stays inside the rim cone, so the largest stable transverse force is
    ``normal_N · tan α(φ)`` in closed form.

    Parameters
    ----------
    cap : GlenoidCap, optional
        The glenoid; :data:`NATIVE`'s by default (or ``geometry``'s).
    cartilage : bool
        With the cartilage layers (the default), the limit is the largest transverse force the
        elastic layers carry (:func:`shoulder.analysis.pressure.cartilage_stability_limit`): on a nearly
        conforming cap the whole cap is loaded and the head rides over the rim before the
        resultant reaches it. This is what Forcades Pujol (2014)'s FE model, which has cartilage, tests.
        ``False`` gives the rigid closed form ``normal_N · tan α``.
    geometry : JointGeometry, optional
        The joint (head, clearance, cap) for the cartilage limit; :data:`NATIVE` by default.
    """
    if geometry is not None and cap is None:
        cap = geometry.cap
    cap = NATIVE.cap if cap is None else cap
    for name, value in (("normal_N", normal_N), ("transverse_N", transverse_N)):
        if not np.isfinite(value) or value < 0:
            raise ValueError(f"{name}={value!r}: must be a non-negative number of newtons")
    if normal_N == 0:
        raise ValueError("normal_N=0: the test needs a compressive load along the glenoid axis")
    n = cap.axis
    t = np.asarray(direction, float)
    if t.shape != (3,) or not np.all(np.isfinite(t)):
        raise ValueError(f"direction={direction!r}: must be a 3-vector in the scapula ISB frame")
    t = t - (t @ n) * n
    if np.linalg.norm(t) < 1e-9:
        raise ValueError(f"direction={direction!r} is along the glenoid axis; a transverse direction must have a component across it")
    t = t / np.linalg.norm(t)
    local = cap.frame.T @ t
    phi = float(np.arctan2(local[1], local[0]))
    alpha = float(cap.rim_angle(phi))
    limit = float(normal_N * np.tan(alpha))
    if cartilage:
        joint = geometry if geometry is not None else dataclasses.replace(NATIVE, cap=cap) if cap is not NATIVE.cap else NATIVE
        limit = float(cartilage_stability_limit(joint, normal_N, t))
    ratio = transverse_N / limit
    load = -normal_N * n + transverse_N * t  # on the head: into the socket and across
    return StabilityTest(
        stable=bool(ratio <= 1.0), limit_N=limit, normal_N=float(normal_N), transverse_N=float(transverse_N),
        direction=t, azimuth_rad=phi, rim_angle_rad=alpha, ratio=float(ratio), resultant_N=load, cap=cap,
    )  # fmt: skip


def stability_for_results(model, results, cap: GlenoidCap | None = None):
    """Per-frame stability of a load-sharing solution (DataFrame indexed by ``time_s``).

    Columns: ``angle_deg`` (reaction from the glenoid axis), ``rim_angle_deg`` (in the contact's
    azimuth), ``azimuth_deg`` (0 anterior, 90 superior), ``stability_ratio`` and ``on_cap``. For
    the clearance law the contact point is where d points (the Hertz force is along −d), so a
    frame with ``on_cap`` False is one whose head has left the cap: a loss of contact, which the load
    sharing prevents by default (``Options.stability``; the solve's own figures are ``results.rim``)
    and allows with ``stability=False`` (the unbounded socket).

    ``cap`` defaults to the cap of the joint the solve used (``results.options.geometry``).
    """
    import pandas as pd

    if cap is None:
        cap = results.options.geometry.cap
    A_s = np.asarray(model.isb_frames["scapula"].rotation)
    s = stability(cap, np.asarray(results.gh_force_body_N, float) @ A_s)
    return pd.DataFrame(
        {
            "angle_deg": np.rad2deg(s.angle_rad),
            "rim_angle_deg": np.rad2deg(s.rim_angle_rad),
            "azimuth_deg": np.rad2deg(s.azimuth_rad),
            "stability_ratio": s.ratio,
            "on_cap": s.on_cap,
        },
        index=pd.Index(results.t, name="time_s"),
    )


def cartilage_stability_limit(
    geometry: JointGeometry,
    normal_N: float,
    direction,
    layers: CartilageLayers | None = None,
    *,
    mesh: CapMesh | None = None,
    tolerance_N: float = 1.0,
) -> float:
    """Largest transverse force (N) that the cartilage of ``geometry``'s cap carries with ``normal_N`` along the axis.

    The rigid limit of :func:`~shoulder.joint.glenoid.stability_test`, ``normal_N · tan α``, holds for
    a sphere in a cap that touches at one point. With an elastic layer on a nearly conforming
    cap the whole cap is loaded, the resultant is a pressure-weighted mean of the cap's normals,
    and it cannot tilt all the way to the rim: the head rides over the rim earlier. This finds,
    by bisection on the transverse force, the largest one for which :func:`contact_pressure`
    finds a head position carrying the load (its Newton iteration converges, strain ≤ 90 %).
    It tends to the rigid limit as the layers stiffen (tested).
    """
    mesh = cap_mesh(geometry.cap) if mesh is None else mesh
    rigid = stability_test(normal_N, 0.0, direction, cap=geometry.cap, cartilage=False)

    def carried(T: float) -> bool:
        load = stability_test(normal_N, T, direction, cap=geometry.cap, cartilage=False).resultant_N
        try:
            contact_pressure(mesh, layers, head_radius_m=geometry.contact.head_radius_m, force_N=-load)
        except GeometryError:
            return False
        return True

    lo, hi = 0.0, rigid.limit_N
    if carried(hi * (1 - 1e-9)):
        return hi
    if not carried(lo):
        return 0.0
    while hi - lo > tolerance_N:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if carried(mid) else (lo, mid)
    return lo
