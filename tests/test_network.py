"""The random spectrin network (rbc_ngs.mechanics.network): cv = 0 is the regular network, the
seed fixes the run, the field's correlation length, the shifted log-normal's moments, the
stress-free reference element by element, the forces and tangent of a heterogeneous membrane
against differences of its energy, and bad input."""
import dataclasses

import numpy as np
import pytest
from scipy.optimize import minimize_scalar
from scipy.spatial import cKDTree

from rbc_ngs.cli import main
from rbc_ngs.experiments import tweezers
from rbc_ngs.geometry import icosphere
from rbc_ngs.mechanics import ShellModel, network
from rbc_ngs.mechanics.laws import in_plane_response
from rbc_ngs.mechanics.model import material_vector
from rbc_ngs.mechanics.newton import solve_load_steps
from rbc_ngs.mechanics.planar import shear_patch, square_patch
from rbc_ngs.params import MembraneParameters

RANDOM = MembraneParameters(network="random", network_cv=0.15,
                            network_correlation_length=1.5e-6, network_seed=7)


@pytest.fixture(scope="module")
def sphere():
    X, f = icosphere(3, radius=3e-6)              # 1,280 triangles, mean edge 0.41 µm
    u = 0.03 * 3e-6 * np.random.default_rng(3).standard_normal(X.shape) / 3
    return X, f, u


def sheared(params, traction=2e-6):
    """The displacement of the flat patch (2 µm, 32 triangles) in pure shear at `traction`."""
    patch, load, constraints = shear_patch(2e-6, traction, params, divisions=4)
    path = solve_load_steps(patch, lambda lam: lam * load, [0.0, 0.5, 1.0], constraints)
    return path.steps[-1].u


def test_zero_cv_is_the_regular_network(sphere):
    X, f, u = sphere
    zero = dataclasses.replace(RANDOM, network_cv=0.0)
    regular, flat = ShellModel(X, f, MembraneParameters()), ShellModel(X, f, zero)
    force = regular.internal_force(u)
    assert np.abs(flat.internal_force(u) - force).max() <= 1e-9 * np.abs(force).max()
    K0, K1 = regular.tangent(u).sparse, flat.tangent(u).sparse
    assert abs(K1 - K0).max() <= 1e-9 * abs(K0).max()
    u_regular = sheared(MembraneParameters())
    assert np.abs(sheared(zero) - u_regular).max() <= 1e-9 * np.abs(u_regular).max()


def test_the_seed_fixes_the_run():
    one, again = sheared(RANDOM), sheared(dataclasses.replace(RANDOM))
    other = sheared(dataclasses.replace(RANDOM, network_seed=8))
    scale = np.abs(one).max()
    assert np.abs(again - one).max() <= 1e-9 * scale
    assert np.abs(other - one).max() > 1e-3 * scale


def test_correlation_length_of_the_field():
    """The empirical correlation ρ(r) = ⟨g_i g_j⟩ (the field has mean 0 and variance 1 by
    construction) over element pairs in distance bins of 0.25 ℓ, averaged over 16 seeds, pairs
    of elements at least 3ℓ (the kernel's cut) from the patch's edge; ℓ is the least-squares fit
    of exp(−r²/(2ℓ²)) to it for r < 2.5 ℓ."""
    side, length = 24e-6, 1.5e-6
    X, tri = square_patch(side, 48)               # 4,608 triangles, mean edge 0.57 µm
    centroids, normals, areas = network.element_geometry(X, tri)
    kernel = network.smoothing_kernel(centroids, normals, areas, length)
    inner = np.flatnonzero(np.all(np.abs(centroids[:, :2] - side / 2) <= side / 2 - 3 * length,
                                  axis=1))
    tree = cKDTree(centroids[inner])
    pairs = tree.sparse_distance_matrix(tree, 2.5 * length, output_type="ndarray")
    edges = np.arange(0.0, 2.5001, 0.25) * length
    b = np.digitize(pairs["v"], edges) - 1
    products = np.zeros(len(edges) - 1)
    for seed in range(16):
        g = network.unit_field(kernel, areas, seed)[inner]
        products += np.bincount(b, g[pairs["i"]] * g[pairs["j"]], minlength=len(edges) - 1)
    rho = products / (16 * np.bincount(b, minlength=len(edges) - 1))
    r = np.bincount(b, pairs["v"], minlength=len(edges) - 1) / np.bincount(b)
    t = r / length
    fit = minimize_scalar(lambda ell: np.sum((rho - np.exp(-t**2 / (2 * ell**2))) ** 2),
                          bounds=(0.2, 5.0), method="bounded", options={"xatol": 1e-6}).x
    assert fit == pytest.approx(1.0, rel=0.2)          # in units of the requested length
    assert rho[0] == pytest.approx(1.0, abs=0.1)   # the first bin holds the variance 1


def test_the_contour_length_is_a_shifted_log_normal():
    g = np.random.default_rng(0).standard_normal(1_000_000)
    L = network.contour_lengths(RANDOM, g)
    mean = RANDOM.contour_length
    assert L.mean() == pytest.approx(mean, rel=5 * 0.15 / 1000)          # 5 standard errors
    assert L.std() / mean == pytest.approx(0.15, rel=0.01)
    assert L.min() > RANDOM.rest_length
    steep = network.contour_lengths(dataclasses.replace(RANDOM, network_cv=2.0), g)
    assert steep.min() > RANDOM.rest_length                                 # x0 < 1 always


def test_the_random_reference_is_stress_free_element_by_element(sphere):
    X, f, u = sphere
    model = ShellModel(X, f, RANDOM)
    lengths = model.contour_lengths
    assert lengths.std() / lengths.mean() > 0.1          # the network is heterogeneous
    again, coeffs = network.element_coefficients(RANDOM, X, f)
    assert np.array_equal(again, lengths)
    assert np.unique(coeffs, axis=0).shape[0] == len(f)  # one row per element
    w_scale = max(np.abs(in_plane_response(np.full(3, 0.01), c)[1]).max() for c in coeffs)
    for c in coeffs:
        assert np.abs(in_plane_response(np.zeros(3), c)[1]).max() <= 1e-12 * w_scale
    f0 = model.internal_force(np.zeros_like(X))
    assert np.abs(f0).max() <= 1e-12 * np.abs(model.internal_force(u)).max()


def test_forces_and_tangent_of_the_random_network_are_derivatives_of_its_energy(sphere):
    X, f, u = sphere
    model = ShellModel(X, f, RANDOM)
    force = model.internal_force(u)
    v, h = np.random.default_rng(4).standard_normal(X.shape) * 1e-9, 1e-3
    fd = (model.energy(u + h * v)["total"] - model.energy(u - h * v)["total"]) / (2 * h)
    assert fd == pytest.approx(np.sum(force * v), rel=1e-6)
    Kv = model.tangent(u) @ v.ravel()
    Kv_fd = (model.internal_force(u + h * v) - model.internal_force(u - h * v)).ravel() / (2 * h)
    assert np.linalg.norm(Kv - Kv_fd) <= 1e-6 * np.linalg.norm(Kv)
    dz = material_vector(dataclasses.replace(RANDOM, persistence_length=20e-9)) \
        - material_vector(RANDOM)
    with pytest.raises(ValueError, match="need membrane.network = 'regular'"):
        model.internal_force_derivative(u, dz)


@pytest.mark.parametrize("kwargs, message", [
    ({"network": "lattice"}, "network must be one of regular, random"),
    ({"network_cv": 0.1}, "membrane.network_cv is an option of network = 'random'"),
    ({"network_seed": 3}, "membrane.network_seed is an option of network = 'random'"),
    ({"network": "random", "network_correlation_length": 1e-6},
     "membrane.network_cv is required with network = 'random'"),
    ({"network": "random", "network_cv": -0.1, "network_correlation_length": 1e-6},
     r"network_cv must be a number in \[0, inf\)"),
    ({"network": "random", "network_cv": 0.1, "network_correlation_length": 0.0},
     r"network_correlation_length must be a number in \(0, inf\)"),
    ({"network": "random", "network_cv": 0.1, "network_correlation_length": 1e-6,
      "network_seed": 1.5}, "network_seed must be an integer ≥ 0"),
    ({"network": "random", "network_cv": 0.1, "network_correlation_length": 1e-6,
      "law": "skalak", "shear_modulus": 6e-6, "area_modulus": 4e-4},
     "network = 'random' varies the spectrin network of law = 'microstructural'"),
])
def test_bad_network_input(kwargs, message):
    with pytest.raises(ValueError, match=message):
        MembraneParameters(**kwargs)


def test_a_correlation_length_below_two_elements_is_refused(sphere):
    X, f, _ = sphere
    with pytest.raises(ValueError, match="must be at least 2 element sizes"):
        ShellModel(X, f, dataclasses.replace(RANDOM, network_correlation_length=0.5e-6))


def test_a_random_network_needs_the_full_cell():
    with pytest.raises(ValueError, match="needs symmetry = 'none'"):
        tweezers.Settings(membrane=RANDOM)
    assert tweezers.Settings(membrane=RANDOM, symmetry="none").membrane == RANDOM


@pytest.mark.parametrize("assignments, message", [
    (["membrane.network_cv=0.1"], "membrane.network_cv is an option of network = 'random'"),
    (["membrane.network=random", "membrane.network_cv=0.1",
      "membrane.network_correlation_length=1e-6"], "needs symmetry = 'none'"),
])
def test_cli_bad_network_is_one_line_and_exit_2(assignments, message, capsys):
    argv = ["tweezers"] + [a for s in assignments for a in ("--set", s)]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
