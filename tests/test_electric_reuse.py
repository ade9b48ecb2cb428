"""Repeated electric solves on a moving mesh (PotentialSolver) and the traction evaluated once
(membrane_sample) against fresh cold solves, a direct factorisation and the one-shot functions.

Accuracy criterion of the iterative solves: CG stops at a preconditioned residual ``|r·Cr|^½``
below 1e-10 × that of a zero start. A fresh cold solve meets it with C the two-level
preconditioner of the current matrix; a reused solve measures it with the preconditioner it kept
(built on another geometry), so the check measures both in the fresh C: the reused solve must meet
it within a factor 2 (the spectral equivalence of the two preconditioners, for a mesh moved by a
few per cent, and the drift of CG's recursive residual).
"""
import numpy as np
import pytest

from rbc_ngs.coupling import MeshMotion
from rbc_ngs.electric import (MembraneFields, PotentialSolver, half_cell_force, membrane_sample,
                              nodal_loads, resultant, solve_potential)
from rbc_ngs.electric.preconditioners import two_level_preconditioner, vertex_patches
from rbc_ngs.geometry import chamber_domain, membrane_surface
from rbc_ngs.params import ElectricalParameters

PARAMS = ElectricalParameters()
TOL = 1e-10     # CG's tolerance (the default)
KEPT = 10 ** 6  # refresh_iterations: the first preconditioner is kept
FRESH = {}      # (stretch, voltage): the cold solve and its residual probe on that geometry


@pytest.fixture(scope="module")
def chamber():
    # a small chamber (15,000 dofs): the cell 12 µm between 30 µm electrodes
    domain = chamber_domain(order=2, membrane_h=1.5e-6, far_h=8e-6, electrode_size=30e-6,
                            gap=12e-6, split_axis=0)
    surface = membrane_surface(domain.mesh)
    return domain, surface, MeshMotion(domain.mesh, surface.vertex_numbers,
                                       curvature=domain.curvature)


def potentials(voltage):
    return {"electrode_1": -0.5 * voltage, "electrode_2": 0.5 * voltage}


def difference(solution, reference) -> float:
    x, y = solution.gfu.vec.FV().NumPy(), reference.gfu.vec.FV().NumPy()
    return np.abs(x - y).max() / np.abs(y).max()


class ResidualProbe:
    """The matrix, load and a fresh two-level preconditioner of (16) on the current geometry:
    the preconditioned residual of a solution relative to that of a zero start."""

    def __init__(self, domain, voltage):
        self.solver = PotentialSolver(domain, PARAMS, solver="cg", parallel=False)
        self.cold = self.solver.solve(potentials(voltage))      # assembles the forms
        s = self.solver
        self.pre = two_level_preconditioner(s._a, s.fes, s._free)

    def norm(self, vector) -> float:
        s = self.solver
        r = s._f.vec.CreateVector()
        r.data = s._f.vec - s._a.mat * vector
        w = r.CreateVector()
        w.data = self.pre * r
        return np.sqrt(abs(w.InnerProduct(r, conjugate=False)))

    def ratio(self, solution) -> float:
        zero = solution.gfu.vec.CreateVector()
        zero[:] = 0
        return self.norm(solution.gfu.vec) / self.norm(zero)


def stretch(surface, amount):
    """Membrane displacement: an affine stretch along the field, contraction across it (m)."""
    return surface.vertices * np.array([amount, -0.5 * amount, -0.5 * amount])


@pytest.mark.parametrize("preconditioner", PotentialSolver.PRECONDITIONERS)
def test_reused_solves_equal_fresh_cold_solves(chamber, preconditioner):
    """One solver through a potential, a mesh deformation and a change of potential: each warm-started solve with the first preconditioner kept meets the accuracy
    criterion of a cold solve with a fresh preconditioner on the same geometry."""
    domain, surface, motion = chamber
    solver = PotentialSolver(domain, PARAMS, solver="cg", preconditioner=preconditioner,
                             refresh_iterations=KEPT, parallel=False)
    sequence = [(0.0, 1.0), (0.03, 1.0), (0.03, 2.5)]
    try:
        for k, (amount, voltage) in enumerate(sequence):
            motion.apply(stretch(surface, amount))
            reused = solver.solve(potentials(voltage))
            if (amount, voltage) not in FRESH:  # the same geometries for every preconditioner
                FRESH[amount, voltage] = ResidualProbe(domain, voltage)
            probe = FRESH[amount, voltage]
            assert probe.ratio(probe.cold) <= TOL
            assert probe.ratio(reused) <= 2 * TOL
            if k:  # the warm start and the kept preconditioner save iterations
                assert reused.iterations < probe.cold.iterations
    finally:
        motion.apply(np.zeros_like(surface.vertices))
    assert solver.stats["solves"] == len(sequence)
    assert solver.stats["preconditioner_builds"] == 1


def test_refresh_rebuilds_the_preconditioner_and_the_start_scales(chamber):
    """refresh_iterations = 0 rebuilds for every solve; on an unchanged geometry the warm start of
    a scaled potential is the solution itself (linearity): no CG iteration beyond the check;
    after reset the solve is the first one again."""
    domain, _, _ = chamber
    solver = PotentialSolver(domain, PARAMS, solver="cg", refresh_iterations=0, parallel=False)
    first = solver.solve(potentials(1.0))
    scaled = solver.solve(potentials(-3.0))
    assert solver.stats["preconditioner_builds"] == 2
    assert scaled.iterations <= 2
    # the start's residual is already at the 1e-10 level: CG changes it by less than that
    x, y = scaled.gfu.vec.FV().NumPy(), first.gfu.vec.FV().NumPy()
    assert np.abs(x + 3.0 * y).max() < 1e-9 * np.abs(3.0 * y).max()
    solver.reset()  # forgets the start: the cold solve again
    again = solver.solve(potentials(1.0))
    assert again.iterations == first.iterations
    # the same CG path, to round-off (the factorisation's sums are not bitwise reproducible)
    assert np.abs(again.gfu.vec.FV().NumPy() - y).max() < 1e-12 * np.abs(y).max()
    with pytest.raises(ValueError, match="electrode_potentials"):
        solver.solve({"electrode_1": 1.0})
    with pytest.raises(ValueError, match="preconditioner"):
        PotentialSolver(domain, PARAMS, preconditioner="ilu")
    with pytest.raises(ValueError, match="refresh_iterations"):
        PotentialSolver(domain, PARAMS, refresh_iterations=-1)


def test_changed_parameters_equal_a_fresh_solver(chamber):
    """set_parameters keeps the spaces, forms and preconditioner: its solves meet the accuracy
    criterion of a solve by a fresh solver made with the new parameters (measured in that one's
    fresh preconditioner), also when changed back, and the fields use the new admittance; a
    change of the space's structure is refused."""
    import dataclasses

    domain, _, _ = chamber
    changed = dataclasses.replace(PARAMS, membrane_capacitance=1.3 * PARAMS.membrane_capacitance,
                                  sigma_cell=0.7 * PARAMS.sigma_cell, frequency=2e6)

    def residual_ratio(params, solution):
        fresh = PotentialSolver(domain, params, solver="cg", parallel=False)
        fresh.solve(potentials(1.0))                        # assembles the forms
        pre = two_level_preconditioner(fresh._a, fresh.fes, fresh._free)

        def norm(vector):
            r = fresh._f.vec.CreateVector()
            r.data = fresh._f.vec - fresh._a.mat * vector
            w = r.CreateVector()
            w.data = pre * r
            return np.sqrt(abs(w.InnerProduct(r, conjugate=False)))

        zero = solution.gfu.vec.CreateVector()
        zero[:] = 0
        return norm(solution.gfu.vec) / norm(zero)

    solver = PotentialSolver(domain, PARAMS, solver="cg", refresh_iterations=KEPT,
                             parallel=False)
    first = solver.solve(potentials(1.0))
    solver.set_parameters(changed)
    solution = solver.solve(potentials(1.0))
    assert residual_ratio(changed, solution) <= 2 * TOL
    assert residual_ratio(PARAMS, solution) > 1e3 * TOL   # the parameters did change (16)
    assert difference(solution, first) > 1e-2
    assert solution.params is changed
    assert solution.admittance(domain.mesh(0, 0, 0)) == pytest.approx(changed.membrane_admittance)
    solver.set_parameters(PARAMS)
    assert residual_ratio(PARAMS, solver.solve(potentials(1.0))) <= 2 * TOL
    assert solver.stats["preconditioner_builds"] == 1
    with pytest.raises(ValueError, match="ideal_electrodes"):
        solver.set_parameters(dataclasses.replace(PARAMS, electrode_capacitance=float("inf")))


def test_vertex_patches_cover_the_free_dofs(chamber):
    """At p = 2 every dof is a vertex or an edge dof: the patches cover all free dofs, each edge
    dof lies in the patches of its two vertices and each vertex dof in its own only."""
    domain, _, _ = chamber
    solver = PotentialSolver(domain, PARAMS, solver="cg")
    free = solver._free
    patches = vertex_patches(solver.fes, free)
    counts = np.bincount(np.concatenate(patches), minlength=solver.fes.ndof)
    free = np.array([free[i] for i in range(solver.fes.ndof)])
    assert np.all(counts[~free] == 0)
    assert set(np.unique(counts[free])) == {1, 2}


def test_one_sample_gives_the_loads_and_forces_of_the_one_shot_functions(chamber):
    """On a deformed mesh: the traction evaluated once gives the nodal loads, the resultant, the
    half-cell force and the loads of the half as the one-shot functions (which evaluate it on
    the faces asked for only) to round-off."""
    domain, surface, motion = chamber
    try:
        motion.apply(stretch(surface, 0.03))
        traction = MembraneFields(solve_potential(domain, PARAMS, potentials(2.0))).traction()
        mesh, half, order = domain.mesh, domain.positive_faces, 6
        sample = membrane_sample(traction, mesh, order)
        loads = nodal_loads(traction, mesh, surface, order=order)
        scale = np.abs(loads).max()
        assert np.allclose(sample.nodal_loads(surface), loads, rtol=0, atol=1e-13 * scale)
        assert np.allclose(sample.nodal_loads(surface, half),
                           nodal_loads(traction, mesh, surface, half, order), rtol=0,
                           atol=1e-13 * scale)
        force = half_cell_force(traction, domain, order)
        assert np.allclose(sample.half_cell_force(domain), force, rtol=0,
                           atol=1e-12 * np.abs(force).max())
        assert np.allclose(sample.resultant(half), resultant(traction, mesh, half, order),
                           rtol=0, atol=1e-12 * np.abs(force).max())
        assert np.allclose(sample.nodal_loads(surface, half).sum(axis=0), force, rtol=0,
                           atol=1e-9 * np.abs(force).max())
    finally:
        motion.apply(np.zeros_like(surface.vertices))
