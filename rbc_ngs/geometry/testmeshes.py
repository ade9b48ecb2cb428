"""Meshes without netgen for the shell's verification: the icosphere and the biconcave cell of
eq. (58) mapped from it, and a smooth random displacement field on them."""
from __future__ import annotations

import numpy as np

from .shapes import RBC_COEFFICIENTS, RBC_RADIUS


def icosphere(level: int, radius: float = 1.0):
    """Icosahedron refined `level` times (edge midpoints projected on the sphere): vertices (n, 3)
    (units of `radius`) and outward triangles; 20 · 4^level triangles, no netgen."""
    t = (1 + 5 ** 0.5) / 2
    v = np.array([(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t), (0, -1, -t),
                  (0, 1, -t), (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)], float)
    f = np.array([(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4),
                  (11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8),
                  (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)])
    v /= np.linalg.norm(v, axis=1)[:, None]
    for _ in range(level):
        e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        uniq, inv = np.unique(e, axis=0, return_inverse=True)
        mid = v[uniq].mean(axis=1)
        v = np.vstack([v, mid / np.linalg.norm(mid, axis=1)[:, None]])
        ab, bc, ca = (len(v) - len(uniq) + inv.reshape(3, -1)).tolist()
        a, b, c = f.T.tolist()
        f = np.array([[a, ab, ca], [ab, b, bc], [ca, bc, c],
                      [ab, bc, ca]]).transpose(0, 2, 1).reshape(-1, 3)
    return v * radius, f


def icosphere_cell(level: int):
    """Biconcave cell of eq. (58) meshed without netgen (verification meshes of the shell): the
    unit-sphere point (x, y, z) of :func:`icosphere` maps to (R x, R y, z R/2 (C0 + C1 r² + C2 r⁴)),
    r² = x² + y² (the profile with r/R = sin(polar angle), smooth at the rim). Vertices in m."""
    v, f = icosphere(level)
    r2 = v[:, 0] ** 2 + v[:, 1] ** 2
    c0, c1, c2 = RBC_COEFFICIENTS
    h = 0.5 * (c0 + c1 * r2 + c2 * r2 ** 2)
    return np.column_stack([v[:, 0], v[:, 1], v[:, 2] * h]) * RBC_RADIUS, f


def smooth_displacement(vertices, amplitude: float, seed: int):
    """A smooth random field on `vertices` (verification of the shell): the sum of three plane
    waves of wavelength = the cell diameter with random directions, phases and polarisations,
    scaled so that its largest component is `amplitude`."""
    rng = np.random.default_rng(seed)
    u = np.zeros_like(vertices)
    for _ in range(3):
        k = rng.standard_normal(3)
        k *= 2 * np.pi / (2 * RBC_RADIUS * np.linalg.norm(k))
        u += np.sin(vertices @ k + rng.uniform(0, 2 * np.pi))[:, None] * rng.standard_normal(3)
    return amplitude * u / np.abs(u).max()
