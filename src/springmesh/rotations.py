"""Rotations as unit quaternions (w, x, y, z), springmesh's convention; scipy does the algebra."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.spatial.transform import Rotation, Slerp


def rotation(q: Sequence[float] | np.ndarray) -> Rotation:
    """scipy Rotation of one quaternion (4,) or of many (K, 4), scalar first."""
    return Rotation.from_quat(np.asarray(q, float), scalar_first=True)


def quat_multiply(a: Sequence[float], b: Sequence[float]) -> np.ndarray:
    """The rotation a after b."""
    return (rotation(a) * rotation(b)).as_quat(scalar_first=True)


def quat_about(axis: Sequence[float], angle: float) -> np.ndarray:
    a = np.asarray(axis, float)
    return Rotation.from_rotvec(angle * a / np.linalg.norm(a)).as_quat(scalar_first=True)


def quat_rotate(q: Sequence[float], v: np.ndarray) -> np.ndarray:
    """Rotate vectors (..., 3) by the unit quaternion q."""
    return rotation(q).apply(np.asarray(v, float))


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """(K, 4) quaternions (w, x, y, z) to (K, 3, 3) rotation matrices (normalised first)."""
    return rotation(np.asarray(q, float).reshape(-1, 4)).as_matrix().reshape(-1, 3, 3)


def quat_from_matrix(r: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices to (..., 4) quaternions (w, x, y, z), w >= 0."""
    r = np.asarray(r, float)
    q = Rotation.from_matrix(r.reshape(-1, 3, 3)).as_quat(canonical=True, scalar_first=True)
    return q.reshape(r.shape[:-2] + (4,))


def slerp(q0: Sequence[float], q1: Sequence[float], s: float) -> np.ndarray:
    """Spherical interpolation from q0 (s = 0) to q1 (s = 1), the short way round."""
    return Slerp([0.0, 1.0], Rotation.concatenate([rotation(q0), rotation(q1)]))(s).as_quat(
        scalar_first=True
    )
