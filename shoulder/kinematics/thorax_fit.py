"""Gaps in marker trajectories, and the thorax's pose in the laboratory, for :mod:`shoulder.ik`.

* A sample is missing where it is NaN, or exactly (0, 0, 0) for a marker that is not at the
  origin in every frame (files that write zeros for dropouts; a thorax-relative file's IJ is at
  the origin in every frame, a real position).
* Short gaps are interpolated linearly where the markers left would not determine the pose.
* The thorax's pose is the weighted rigid least-squares fit of its mapped markers onto the
  model's, by the singular value decomposition of their covariance (Kabsch 1976).

References
----------
Kabsch W. A solution for the best rotation to relate two sets of vectors. Acta Crystallogr A
32(5):922-923, 1976.
"""

from __future__ import annotations

import numpy as np

from shoulder.errors import MarkerMapError, MotionError
from shoulder.model.markers import model_markers

__all__ = ["detect_up", "fill_gaps", "fit_thorax", "gap_error", "missing_samples", "thorax_pose"]


def missing_samples(y: np.ndarray) -> np.ndarray:
    """(n, k) True where a sample of trajectories y (n, k, 3) is missing.

    NaN or infinite coordinates are missing; so is an exact (0, 0, 0), unless the marker is at
    the origin in every frame (a thorax-relative file's IJ), which is a real position.
    """
    bad = ~np.isfinite(y).all(axis=2)
    zero = np.all(y == 0.0, axis=2)
    always = zero.all(axis=0)
    return bad | (zero & ~always[None, :])


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Runs [start, stop) of True in a 1-D mask."""
    d = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def fill_gaps(y: np.ndarray, missing: np.ndarray, frames: np.ndarray, max_gap: int):
    """Interpolate each marker linearly across its gaps that touch ``frames`` (n,) and are at most max_gap long.

    Returns the filled y and missing, the mask of filled samples, and the gaps that could not be
    filled as (marker, start, stop, why).
    """
    y, missing = y.copy(), missing.copy()
    filled = np.zeros_like(missing)
    failed = []
    n = len(y)
    for j in range(y.shape[1]):
        for a, b in _runs(missing[:, j]):
            if not frames[a:b].any():
                continue
            if a == 0 or b == n or b - a > max_gap:
                why = "at the start of the trial" if a == 0 else ("at its end" if b == n else f"longer than {max_gap} frames")
                failed.append((j, int(a), int(b), why))
                continue
            s = (np.arange(a, b) - (a - 1)) / (b - a + 1)
            y[a:b, j] = y[a - 1, j] + s[:, None] * (y[b, j] - y[a - 1, j])
            missing[a:b, j] = False
            filled[a:b, j] = True
    return y, missing, filled, failed


def gap_error(source, t, labels, failed, bad, what) -> MotionError:
    """The error for the first unfilled gap that overlaps the undetermined frames ``bad``."""
    for j, a, b, why in failed:
        if bad[a:b].any():
            return MotionError(
                f"{source}: marker {labels[j]!r} is missing in frames {a}-{b - 1} (t = {t[a]:.4g}-{t[b - 1]:.4g} s), "
                f"which leaves {what} undetermined there, and the gap is {why}, too long to interpolate; fill it, "
                "map another marker of that body, or raise max_gap_s"
            )
    k = int(np.argmax(bad))
    return MotionError(f"{source}: frame {k} (t = {t[k]:.4g} s): {what} is undetermined by the markers present")


def fit_thorax(x: np.ndarray, y: np.ndarray, w: np.ndarray):
    """Weighted rigid fits y ≈ R x + o per frame (Kabsch), vectorised.

    Parameters
    ----------
    x : ndarray, shape (k, 3)
        Model points (thorax frame), m.
    y : ndarray, shape (n, k, 3)
        Measured points, m (any finite value where ``w`` is 0).
    w : ndarray, shape (n, k)
        Weights, 0 for a missing point.

    Returns
    -------
    R : ndarray, shape (n, 3, 3)
    o : ndarray, shape (n, 3)
    """
    ws = w / w.sum(axis=1, keepdims=True)
    xc = ws @ x  # (n, 3)
    yc = np.einsum("nk,nki->ni", ws, y)
    X = x[None] - xc[:, None]
    Y = y - yc[:, None]
    H = np.einsum("nk,nki,nkj->nij", ws, X, Y)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(np.swapaxes(Vt, 1, 2) @ np.swapaxes(U, 1, 2)))
    D = np.zeros((len(d), 3, 3))
    D[:, 0, 0], D[:, 1, 1], D[:, 2, 2] = 1.0, 1.0, d
    R = np.swapaxes(Vt, 1, 2) @ D @ np.swapaxes(U, 1, 2)
    return R, yc - np.einsum("nij,nj->ni", R, xc)


def thorax_pose(model, names, y, missing, w0, max_gap, t, labels, source):
    """Thorax pose per frame from the mapped thorax markers; fills short gaps that leave it undetermined."""
    table = model_markers(model)
    idx = [j for j, n in enumerate(names) if table[n].bodies == ("thorax",)]
    x = np.array([np.mean([p.position for p in table[names[j]].points], axis=0) for j in idx]).reshape(-1, 3)
    spread = np.linalg.svd(x - x.mean(axis=0), compute_uv=False) if len(idx) >= 3 else np.zeros(3)
    if len(idx) < 3 or spread[1] < 0.01:
        have = ", ".join(f"{labels[j]} = {names[j]}" for j in idx) or "none"
        raise MarkerMapError(
            f"the map leaves the thorax undetermined: it maps {len(idx)} thorax marker(s) ({have}); map at least three "
            "not on one line, from IJ, C7, T8, PX, IJ_C7_mid, PX_T8_mid or thorax markers of your own"
        )

    def determined(miss):  # (n, m) missing of the thorax markers -> (n,) bool
        ok = np.zeros(len(miss), bool)
        for pattern in {tuple(r) for r in miss}:
            keep = ~np.array(pattern)
            rows = np.all(miss == np.array(pattern), axis=1)
            if keep.sum() >= 3 and np.linalg.svd(x[keep] - x[keep].mean(axis=0), compute_uv=False)[1] >= 0.01:
                ok[rows] = True
        return ok

    ym, miss = y[:, idx], missing[:, idx]
    bad = ~determined(miss)
    filled = np.zeros_like(miss)
    if bad.any():
        ym, miss, filled, failed = fill_gaps(ym, miss, bad, max_gap)
        still = ~determined(miss)
        if still.any():
            raise gap_error(source, t, [labels[j] for j in idx], failed, still, "the thorax (fewer than three of its markers)")
    wt = np.where(miss, 0.0, w0[idx][None, :])
    R, o = fit_thorax(x, np.where(miss[..., None], 0.0, ym), wt)
    scale = np.sqrt(np.einsum("nk,nk->n", wt, ((ym - ym.mean(axis=1, keepdims=True)) ** 2).sum(-1) * ~miss) / np.einsum("nk,nk->n", wt, ((x - x.mean(axis=0)) ** 2).sum(-1) * ~miss))
    ratio = float(np.nanmedian(scale))
    if not 0.5 < ratio < 2.0:
        raise MotionError(
            f"{source}: the thorax markers are {ratio:.3g} times as far apart as the model's; check the file's units "
            "(the Units of a .trc header) and the labels mapped to thorax markers"
        )
    return R, o, idx, filled


def detect_up(R: np.ndarray) -> str:
    y = np.median(R[:, :, 1], axis=0)
    return "xyz"[int(np.argmax(np.abs(y)))]
