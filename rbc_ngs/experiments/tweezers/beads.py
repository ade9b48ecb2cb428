"""The beads and the constraints u = T ũ of the run: the contact nodes of each rigid bead, the
mirror-symmetric displacements of the one-eighth model or the minimal pole supports of the full
one, and the nodal load pattern of the bead forces."""
from __future__ import annotations

import numpy as np

from ...mechanics.loads import consistent_nodal_loads
from ...mechanics.newton import LinearConstraints
from .settings import Settings


def contact_nodes(vertices: np.ndarray, centre, diameter: float) -> np.ndarray:
    """Nodes of the circular contact area of diameter D about the rim point `centre` (within D/2)."""
    nodes = np.flatnonzero(np.linalg.norm(vertices - np.asarray(centre), axis=1) <= 0.5 * diameter)
    if nodes.size < 3:
        raise ValueError(f"contact_diameter {diameter:g} m holds only {nodes.size} mesh node(s); "
                         "use a larger contact diameter or a finer mesh")
    return nodes


def tweezers_constraints(vertices: np.ndarray, beads: tuple[np.ndarray, np.ndarray],
                         pole_z: float):
    """Rigid beads (one shared x-dof each) and the four symmetric minimal supports at the poles
    (0, 0, ±pole_z) (m; the nearest nodes).

    Returns (LinearConstraints, support dofs whose reactions must vanish).
    """
    top = int(np.argmin(np.linalg.norm(vertices - [0.0, 0.0, pole_z], axis=1)))
    bottom = int(np.argmin(np.linalg.norm(vertices - [0.0, 0.0, -pole_z], axis=1)))
    fixed = [3 * top, 3 * top + 1, 3 * bottom + 1]
    pair = [3 * top + 2, 3 * bottom + 2]
    tied = [3 * beads[0], 3 * beads[1], (np.array(pair), np.array([1.0, -1.0]))]
    constraints = LinearConstraints.from_dofs(3 * len(vertices), fixed=fixed, tied=tied)
    return constraints, np.array(fixed + pair)


def symmetric_constraints(vertices: np.ndarray, beads: tuple[np.ndarray, np.ndarray]):
    """Mirror-symmetric displacements of a mirror-symmetric mesh, with rigid beads.

    A node and its mirror images (its orbit) share one unknown per component c, entering node i
    with the sign of its coordinate x_c; a component normal to a symmetry plane the node lies on is
    zero. The x-dofs of all contact nodes share one unknown (the two beads move symmetrically).
    Returns (LinearConstraints, the constrained-to-zero dofs whose reactions must vanish).
    """
    tiny = 1e-9 * np.abs(vertices).max()  # coordinates closer than this coincide
    _, orbit = np.unique(np.round(np.abs(vertices) / tiny), axis=0,
                         return_inverse=True)
    orbit = orbit.ravel()
    sign = np.where(vertices < 0, -1.0, 1.0)
    on_plane = vertices == 0.0
    contact = np.zeros(len(vertices), bool)
    contact[np.concatenate(beads)] = True
    fixed = np.flatnonzero(on_plane.ravel())
    order = np.argsort(orbit, kind="stable")
    members = np.split(order, np.flatnonzero(np.diff(orbit[order])) + 1)
    tied = [(3 * np.flatnonzero(contact) + 0, sign[contact, 0])]
    for nodes in members:
        for c in range(3):
            if not on_plane[nodes[0], c] and not (c == 0 and contact[nodes[0]]):
                tied.append((3 * nodes + c, sign[nodes, c]))
    constraints = LinearConstraints.from_dofs(3 * len(vertices), fixed=fixed, tied=tied)
    return constraints, fixed


def _loading(s: Settings, X, tri):
    """(bead contact nodes, constraints u = T ũ, support dofs, nodal load pattern at F_max): the
    beads at the rim ±x, the force of each spread over its contact nodes by their lumped areas."""
    rim = s.cell.half_extents[0]
    beads = tuple(contact_nodes(X, [sign * rim, 0.0, 0.0], s.contact_diameter) for sign in (1, -1))
    if s.symmetry == "eighth":
        constraints, supports = symmetric_constraints(X, beads)
    else:
        constraints, supports = tweezers_constraints(X, beads, s.cell.pole_height)
    # lumped nodal areas (a third of each triangle at the node) = nodal loads (42) of a unit traction
    areas = consistent_nodal_loads(X, tri, np.ones_like(X))[:, 0]
    pattern = np.zeros_like(X)
    for sign, nodes in zip((1.0, -1.0), beads):
        a = areas[nodes]
        pattern[nodes, 0] = sign * s.force_max * a / a.sum()
    return beads, constraints, supports, pattern
