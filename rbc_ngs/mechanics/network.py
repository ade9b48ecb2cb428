"""The random spectrin network (``[membrane] network = "random"``): a seeded random field on the
reference membrane mapped to per-element network parameters.

What varies.  The link contour length L_max, element by element; the rest length L0, the
persistence length p, q, T and k_surf stay those of the parameters. L_max is the quantity a
heterogeneous skeleton varies (the number of spectrin repeats between junctions, their partial
unfolding, tetramers against hexamers) and it sets the stiffening: x0 = L0/L_max enters the
link force (eq. 21) nonlinearly and µ0 with it. Varying the link density instead would change
L0 and the plaquette area a0, i.e. the reference metric of the lattice, which the membrane mesh
(one reference configuration) cannot carry. L_max must stay above L0 everywhere (x0 < 1), so its
excess over L0 is log-normal (a shifted log-normal)::

    L_max,e = L0 + (L̄ − L0) exp(s g_e − s²/2),   s² = ln(1 + (cv L̄ / (L̄ − L0))²)

with L̄ = ``contour_length`` and g a unit-variance Gaussian field: E[L_max] = L̄ and
SD[L_max] = cv L̄ exactly (``network_cv`` is the coefficient of variation of L_max itself), and
L_max > L0 for every draw. ``network_cv = 0`` gives L_max,e = L̄: the regular network's numbers.

The field (:func:`smoothing_kernel`, :func:`unit_field`).  Smoothed white noise on the elements
of the reference mesh: independent standard normals ξ_j (``numpy.random.default_rng(seed)``),
weighted by √A_j (white noise of the surface), convolved with the kernel
k(x, y) = exp(−|x − y|²/ℓ²) (1 + n_x·n_y)/2 of the element centroids and unit normals, each
element's value divided by its standard deviation (√(Σ_j k² A_j)), so that every element has
variance 1 exactly. On a flat patch the correlation of two elements a distance r apart is then
exp(−r²/(2ℓ²)) (the convolution of two Gaussians of variance ℓ²/2), ℓ =
``network_correlation_length``; on the cell, r is the chord distance (≈ the geodesic one over
the length ℓ), and the normal factor — 1 on a flat patch — keeps the two faces of the
biconcave dimple (≈ 1 µm apart, opposite normals) from sharing noise. Any kernel gives a valid
Gaussian field this way (its covariance K diag(A) Kᵀ is positive semi-definite); the kernel is
cut at 3ℓ (k < 1.3e-4). A correlation length below two element sizes (the mean edge length of
the reference mesh) is refused: the elements would not resolve the field.

Every element is homogenised with its own L_max (:func:`rbc_ngs.mechanics.laws.dispatch.law_coefficients`),
its hydrostatic constant C_q its own (eq. 33), so the reference stays stress-free element by
element. The elements see an array of coefficient rows (:func:`element_coefficients`); a
regular network is its one row repeated.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from ..params import MembraneParameters
from .laws import law_coefficients

#: The name of the per-element contour length in the VTK output (:func:`cell_data`).
CONTOUR_LENGTH = "contour_length_m"
#: The kernel is cut at this many correlation lengths.
CUTOFF = 3.0
#: The smallest correlation length accepted, in mean edge lengths of the reference mesh.
MIN_ELEMENTS_PER_LENGTH = 2.0


def element_geometry(vertices, triangles):
    """(centroids (m, 3), unit normals (m, 3), areas (m,)) of the triangles, in the units of
    `vertices`."""
    t = np.asarray(vertices, dtype=float)[np.asarray(triangles)]
    cross = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    norm = np.linalg.norm(cross, axis=1)
    return t.mean(axis=1), cross / norm[:, None], 0.5 * norm


def mean_edge_length(vertices, triangles) -> float:
    """The mean length of the triangles' edges (each counted once per triangle side)."""
    t = np.asarray(vertices, dtype=float)[np.asarray(triangles)]
    return float(np.mean(np.linalg.norm(t - np.roll(t, 1, axis=1), axis=2)))


def smoothing_kernel(centroids, normals, areas, length: float):
    """The normalised smoothing operator of the field (module docstring) as a sparse matrix
    (m, m): ``unit_field`` multiplies it with the weighted white noise √A ξ. Lengths in one
    unit (that of `length`)."""
    tree = cKDTree(centroids)
    pairs = tree.sparse_distance_matrix(tree, CUTOFF * length, output_type="ndarray")
    i, j, r = pairs["i"], pairs["j"], pairs["v"]
    k = np.exp(-(r / length) ** 2) * 0.5 * (1.0 + np.einsum("ij,ij->i", normals[i], normals[j]))
    m = len(centroids)
    K = sp.csr_matrix((k, (i, j)), shape=(m, m))
    std = np.sqrt(K.multiply(K) @ areas)
    return sp.diags(1.0 / std) @ K


def unit_field(kernel, areas, seed: int) -> np.ndarray:
    """The unit-variance Gaussian field (m,) of the smoothing operator `kernel`
    (:func:`smoothing_kernel`) drawn with `seed`."""
    noise = np.random.default_rng(seed).standard_normal(len(areas))
    return kernel @ (np.sqrt(areas) * noise)


def contour_lengths(params: MembraneParameters, field) -> np.ndarray:
    """L_max per element (m) of the unit-variance field values `field`: the shifted log-normal of
    the module docstring, mean ``contour_length``, coefficient of variation ``network_cv``."""
    mean, rest = params.contour_length, params.rest_length
    s2 = math.log1p((params.network_cv * mean / (mean - rest)) ** 2)
    return rest + (mean - rest) * np.exp(math.sqrt(s2) * np.asarray(field) - 0.5 * s2)


def element_contour_lengths(params: MembraneParameters, vertices, triangles) -> np.ndarray:
    """L_max per element (m): ``contour_length`` everywhere for a regular network; for a random
    one that of the field of `params` on the reference mesh (`vertices` in m), ValueError for a
    correlation length below two mean edge lengths."""
    if params.network == "regular":
        return np.full(len(triangles), params.contour_length)
    length, h = params.network_correlation_length, mean_edge_length(vertices, triangles)
    if length < MIN_ELEMENTS_PER_LENGTH * h:
        raise ValueError(f"membrane.network_correlation_length must be at least "
                         f"{MIN_ELEMENTS_PER_LENGTH:g} element sizes (mean edge length "
                         f"{h:.3g} m) = {MIN_ELEMENTS_PER_LENGTH * h:.3g} m, got {length:g} m")
    centroids, normals, areas = element_geometry(vertices, triangles)
    kernel = smoothing_kernel(centroids, normals, areas, length)
    return contour_lengths(params, unit_field(kernel, areas, params.network_seed))


def element_coefficients(params: MembraneParameters, vertices, triangles):
    """(L_max (m,) in m, the coefficient array of every element (m, N_COEFFS)) of the network
    of `params` on the reference mesh (:func:`element_contour_lengths`): the one row of
    :func:`~rbc_ngs.mechanics.laws.dispatch.law_coefficients` repeated for a regular network, a
    row per element homogenised with its own L_max (and C_q, eq. 33) for a random one."""
    lengths = element_contour_lengths(params, vertices, triangles)
    if params.network == "regular":
        return lengths, repeated(params, law_coefficients(params), len(lengths))
    return lengths, np.stack([law_coefficients(dataclasses.replace(params, contour_length=float(L)))
                              for L in lengths])


def repeated(params: MembraneParameters, row, m: int) -> np.ndarray:
    """The coefficient row `row` of one law for each of `m` elements (m, N_COEFFS); ValueError
    for a random network, whose elements differ (derivatives along a membrane parameter, as a
    fit takes them, are defined for one row)."""
    if params.network != "regular":
        raise ValueError("derivatives along membrane parameters (fits) need "
                         "membrane.network = 'regular'")
    return np.tile(row, (m, 1))


def cell_data(params: MembraneParameters, lengths) -> dict:
    """The per-element field of a random network for the VTK output
    (:func:`rbc_ngs.io.write_surface_vtk` cell data): {:data:`CONTOUR_LENGTH`: L_max (m)};
    nothing for a regular network."""
    return {CONTOUR_LENGTH: np.asarray(lengths)} if params.network == "random" else {}
