"""Cartilage contact pressure of joint loads and of solved motions: tables per force and per frame.

The cartilage model itself is :mod:`shoulder.joint.cartilage`.
"""

from __future__ import annotations

import numpy as np

from shoulder.joint.cartilage import CapMesh, CartilageLayers, OffCap, cap_mesh, pressure_rows
from shoulder.joint.glenoid import JointGeometry

__all__ = ["pressure_for_forces", "pressure_for_results", "pressure_table"]


def pressure_for_forces(
    geometry: JointGeometry,
    force_N,
    layers: CartilageLayers | None = None,
    *,
    rings: int = 24,
    sectors: int = 72,
    mesh: CapMesh | None = None,
):
    """Per-force pressure summary (DataFrame) for forces of the glenoid on the humerus (n, 3), N, ISB frame.

    Columns: ``peak_MPa``, ``area_mm2``, ``centroid_anterior_mm``, ``centroid_superior_mm``
    (glenoid plane, from the cap's centre), ``centroid_x_mm``, ``centroid_y_mm``,
    ``centroid_z_mm`` (from O, ISB frame), ``approach_mm``, ``edge_loaded``, ``force_N``,
    ``force_error_pct`` (|Σ p A (−u) − F| / |F|), ``stability_ratio``, ``on_cap``, ``carried``.
    A force the cartilage cannot carry raises :class:`~shoulder.errors.InfeasibleFrame`.
    """
    return pressure_table(pressure_rows(geometry, np.atleast_2d(np.asarray(force_N, float)), layers, mesh or cap_mesh(geometry.cap, rings=rings, sectors=sectors)))


def pressure_table(rows, index=None):
    """The DataFrame of :func:`~shoulder.joint.cartilage.pressure_rows`' columns (arrays, which pandas takes faster than lists, when there are rows)."""
    import pandas as pd

    if rows and len(next(iter(rows.values()))):
        rows = {key: np.array(values) for key, values in rows.items()}
    return pd.DataFrame(rows, index=index)


def pressure_for_results(
    model,
    results,
    *,
    geometry: JointGeometry | None = None,
    layers: CartilageLayers | None = None,
    rings: int = 24,
    sectors: int = 72,
    off_cap: OffCap = OffCap.REPORT,
):
    """Per-frame contact pressure of a load-sharing solution (what ``Results.pressure`` shows).

    The GH reaction of every frame (``results.gh_force_body_N``, expressed in the scapula's
    ISB frame) is carried by the cartilage of ``geometry``'s cap: the head's position is
    solved so that the integrated pressure equals it (to 0.001 %). For the clearance law the
    solved position is along the frame's d (the Hertz force is along −d); its depth is the
    cartilage's, not the Hertz law's.

    Parameters
    ----------
    model : shoulder.Model
        The model of ``results`` (its scapula ISB frame).
    results : shoulder.Results
    geometry : JointGeometry, optional
        By default the joint the solve used (``results.options.geometry``).
    layers : CartilageLayers, optional
        Forcades Pujol (2014)'s cartilage by default.

    off_cap : OffCap
        A frame whose reaction points beyond the rim (the head leaves the glenoid: a loss of
        contact), or that the cartilage cannot carry, is a row with ``on_cap`` / ``carried``
        False and NaN pressure columns (``REPORT``, the default), or raises (``RAISE``).

    Returns
    -------
    pandas.DataFrame
        Indexed by ``time_s``; the columns of :func:`pressure_for_forces`, plus
        ``stability_ratio``, ``on_cap`` and ``carried``.

    Raises
    ------
    InfeasibleFrame
        With ``OffCap.RAISE``, the first frame that loses contact (named, with the angles).
    """
    import pandas as pd

    if geometry is None:
        geometry = results.options.geometry
    A_s = np.asarray(model.isb_frames["scapula"].rotation)
    forces = np.asarray(results.gh_force_body_N, float) @ A_s
    t = results.t
    mesh = cap_mesh(geometry.cap, rings=rings, sectors=sectors)
    rows = pressure_rows(geometry, forces, layers, mesh, label=lambda k: f"frame {k} (t = {t[k]:.4g} s)", off_cap=off_cap)
    return pressure_table(rows, index=pd.Index(t, name="time_s"))
