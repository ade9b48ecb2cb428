"""netgen's mesh generation with its failure named: the one call that meshes a geometry."""
from __future__ import annotations

from ..units import LENGTH_UNIT


class MeshingError(RuntimeError):
    """netgen could not mesh a domain; the message names the shape and the sizes used."""


def _generate(geometry, description: str, **options):
    """``geometry.GenerateMesh(**options)`` (sizes in mesh units), netgen's failure as
    :class:`MeshingError` naming `description` and the options in SI."""
    from netgen.libngpy._meshing import NgException

    try:
        return geometry.GenerateMesh(**options)
    except NgException as exc:
        sizes = ", ".join(f"{k}={v * LENGTH_UNIT:.3g} m" if k == "maxh" else f"{k}={v:g}"
                          for k, v in options.items() if k != "perfstepsend")
        raise MeshingError(f"netgen could not mesh {description} ({sizes}): {exc}") from None
