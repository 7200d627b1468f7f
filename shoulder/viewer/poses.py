"""Poses of drawn objects over the frames, and the quaternions that build them (pure numpy)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shoulder.math.rotations import matrix_to_quaternion


@dataclass(frozen=True)
class Poses:
    """Poses of one object over the frames: ``position`` (nf, 3) m, ``quaternion`` (nf, 4) xyzw, ``scale`` (nf, 3)."""

    position: np.ndarray
    quaternion: np.ndarray
    scale: np.ndarray



def quaternions(R: np.ndarray) -> np.ndarray:
    """Quaternions xyzw of rotation matrices (n, 3, 3) (:func:`shoulder.math.rotations.matrix_to_quaternion`)."""
    return matrix_to_quaternion(np.asarray(R, float).reshape(-1, 3, 3))


def quaternion_y_to(u: np.ndarray) -> np.ndarray:
    """Quaternions xyzw of the shortest rotations taking the y axis onto unit vectors u (..., 3)."""
    q = np.stack([u[..., 2], np.zeros(u.shape[:-1]), -u[..., 0], 1.0 + u[..., 1]], axis=-1)
    flip = q[..., 3] < 1e-9  # u ≈ −y: half a turn about x
    q[flip] = (1.0, 0.0, 0.0, 0.0)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def segment_poses(vertices: np.ndarray) -> Poses:
    """Poses of the tubes joining consecutive vertices (nf, nv, 3): (nf·(nv−1)) rows, frame-major.

    A tube is a unit-height cylinder along y centred at the origin: it is moved to the midpoint,
    turned onto the segment and stretched along y by its length (at least 1 µm, never zero).
    """
    a, b = vertices[:, :-1], vertices[:, 1:]
    d = b - a
    length = np.linalg.norm(d, axis=-1)
    u = np.where(length[..., None] > 1e-12, d / np.maximum(length, 1e-300)[..., None], (0.0, 1.0, 0.0))
    scale = np.stack([np.ones_like(length), np.maximum(length, 1e-6), np.ones_like(length)], axis=-1)
    return Poses(position=0.5 * (a + b), quaternion=quaternion_y_to(u), scale=scale)

