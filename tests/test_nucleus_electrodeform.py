"""A nucleus in the electro-deformation: the mirrored chamber of a nucleated cell, the nucleus moved
rigidly with the cell's centre by the mesh motion and rebuilt at its moved place by a remesh, and
the transparent nucleus's run against the run without one."""
import math

import numpy as np
import pytest

from rbc_ngs import ElectricalParameters
from rbc_ngs.cli import main
from rbc_ngs.geometry import CellShape

R, RN = 4e-6, 2.5e-6
CELL = CellShape(shape="sphere", radius=R, nucleus="sphere", nucleus_radius=RN)
MESH = dict(membrane_h=1.0e-6, far_h=5e-6, order=2)  # the coarse preset
CHAMBER = dict(gap=12e-6, electrode_size=12e-6)    # small: a quick test


@pytest.fixture(scope="module")
def runs():
    """One potential step (0.3 V, coarse) of the sphere with a transparent nucleus (nucleoplasm
    = cytoplasm, envelope 1e9 S/m²) and of the sphere without one."""
    from rbc_ngs.experiments.electrodeform import Settings, simulate

    p = ElectricalParameters()
    transparent = ElectricalParameters(sigma_nucleus=p.sigma_cell, eps_nucleus=p.eps_cell,
                                       envelope_conductance=1e9)
    return tuple(simulate(Settings(voltage_max=0.3, steps=1, resolution="coarse", cell=cell,
                                   electrical=electrical, **CHAMBER))
                 for cell, electrical in ((CELL, transparent),
                                          (CellShape(shape="sphere", radius=R), p)))


@pytest.fixture(scope="module")
def domain():
    """The mirrored chamber of the nucleated cell."""
    from rbc_ngs.geometry import mirrored_chamber_domain

    return mirrored_chamber_domain(cell=CELL, **CHAMBER, **MESH)


def _nucleus_vertices(mesh) -> np.ndarray:
    """NGSolve vertex numbers of the vertices of the nucleus's tetrahedra."""
    elements = mesh.ngmesh.Elements3D().NumPy()
    domains = [k + 1 for k, name in enumerate(mesh.GetMaterials()) if name == "nucleus"]
    mine = np.isin(np.asarray(elements["index"]), domains)
    return np.unique(np.asarray(elements["nodes"])[mine, :4] - 1)


def _nucleus_volume(mesh) -> float:
    from ngsolve import Integrate

    return Integrate(1.0, mesh, order=8, definedon=mesh.Materials("nucleus"))


def test_mirrored_chamber_of_a_nucleated_cell(domain):
    """The split nucleus (two domains, their cut ``nucleus_interior``), its envelope curved as
    the membrane is: the nucleus's volume is the sphere's to O(h^(p+1)), the flat-faceted one's
    is not; the envelope's half is a set of faces."""
    from rbc_ngs.electric import MembraneFields, half_cell_force, solve_potential

    mesh = domain.mesh
    assert domain.has_nucleus and domain.nucleus_positive_faces
    assert "nucleus_interior" in mesh.GetBoundaries()
    exact = 4.0 / 3.0 * math.pi * (RN / domain.unit) ** 3
    assert _nucleus_volume(mesh) == pytest.approx(exact, rel=2e-3)
    mesh.UnsetDeformation()
    assert abs(_nucleus_volume(mesh) / exact - 1) > 1e-2
    mesh.SetDeformation(domain.curvature)
    # mirror symmetry: the half envelope's x force is the whole envelope's mirror image
    h = domain.half_lengths[0]
    params = ElectricalParameters(electrode_capacitance=math.inf, frequency=1e8)
    solution = solve_potential(domain, params, {"electrode_1": -h * 1e5, "electrode_2": h * 1e5})
    force = half_cell_force(MembraneFields(solution, interface="envelope").traction(), domain, 6,
                            "envelope")
    assert abs(force[0]) > 0 and np.all(np.abs(force[1:]) < 1e-6 * abs(force[0]))


def test_the_nucleus_moves_rigidly_with_the_cell_centre_and_a_remesh_keeps_it(domain):
    from rbc_ngs.coupling import MeshMotion
    from rbc_ngs.coupling.motion import centre_displacement
    from rbc_ngs.coupling.remeshing import remesh
    from rbc_ngs.geometry import membrane_surface

    surface = membrane_surface(domain.mesh)
    motion = MeshMotion(domain.mesh, surface.vertex_numbers, curvature=domain.curvature)
    initial = motion.state()
    volume = _nucleus_volume(domain.mesh)
    shift = np.array([0.4e-6, -0.2e-6, 0.1e-6])
    d = surface.vertices * np.array([0.1, -0.04, -0.05]) + shift
    d[surface.vertices[:, 0] > 0] *= 1.3  # no longer symmetric: the centre moves by more
    centre = centre_displacement(d)
    assert np.linalg.norm(centre - shift) > 0.1 * np.linalg.norm(shift)
    motion.apply(d)
    nucleus = _nucleus_vertices(domain.mesh)
    moved = motion._vertex_values(motion.deformation)[:, nucleus] \
        - motion._vertex_values(motion._base)[:, nucleus]
    assert np.abs(moved * domain.unit - centre[:, None]).max() < 1e-12 * np.linalg.norm(centre)
    assert _nucleus_volume(domain.mesh) == pytest.approx(volume, rel=1e-12)
    envelope = membrane_surface(domain.mesh, "envelope")
    new = remesh(domain, motion, maxh=MESH["far_h"])
    assert new.has_nucleus and new.nucleus_positive_faces == domain.nucleus_positive_faces
    new_envelope = membrane_surface(new.mesh, "envelope")
    assert np.array_equal(new_envelope.triangles, envelope.triangles)
    assert np.allclose(new_envelope.vertices, envelope.vertices + centre, rtol=0, atol=1e-15)
    assert _nucleus_volume(new.mesh) == pytest.approx(volume, rel=1e-10)  # curved, moved
    motion.restore(initial)


DIAMETERS = ("axial_m", "transverse_m", "polar_m")


def change_of(result, key: str) -> float:
    """The change (m) of the diameter `key` at the last step of `result`."""
    return result.data["steps"][-1][key] - result.data["reference_diameters_m"][
        DIAMETERS.index(key)]


@pytest.mark.slow  # two coupled runs: 15-30 s
def test_a_transparent_nucleus_deforms_the_cell_as_none(runs):
    """Nucleoplasm = cytoplasm, envelope 1e9 S/m²: the diameter changes and the half-cell force
    of the run without a nucleus (the same membrane triangulation) within 0.1 %; the envelope's
    force vanishes, the nucleus moved with the cell's centre."""
    from rbc_ngs.coupling.motion import centre_displacement

    transparent, single = runs
    assert np.array_equal(transparent.problem.surface.triangles, single.problem.surface.triangles)
    assert np.allclose(transparent.problem.surface.vertices, single.problem.surface.vertices,
                       rtol=0, atol=1e-7 * R)  # netgen's surface smoothing: 2.5e-14 m
    step, reference = transparent.data["steps"][-1], single.data["steps"][-1]
    for key in DIAMETERS:
        expected = change_of(single, key)
        assert abs(expected) > 1e-3 * R
        assert change_of(transparent, key) == pytest.approx(expected, rel=1e-3), key
    assert step["half_force_x_N"] == pytest.approx(reference["half_force_x_N"], rel=1e-3)
    assert abs(step["nucleus_half_force_x_N"]) < 1e-3 * reference["half_force_x_N"]
    assert "nucleus_half_force_x_N" not in reference
    problem = transparent.problem
    motion, nucleus = problem.motion, _nucleus_vertices(problem.domain.mesh)
    translation = (motion._vertex_values(motion.deformation)[:, nucleus]
                   - motion._vertex_values(problem.domain.curvature)[:, nucleus])
    assert np.abs(translation * problem.domain.unit
                  - centre_displacement(motion._displacement)[:, None]).max() < 1e-12 * R


def test_nucleus_parameters_without_a_nucleus_are_refused_by_electrodeform(capsys):
    assert main(["electrodeform", "--set", "electrical.sigma_nucleus=1.0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "electrical.sigma_nucleus" in err[0]
