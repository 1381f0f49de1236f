"""gmsh builders of the domains the GSH scenes run on; each returns (mesh, cell_tags, facet_tags)."""

from .builders import BOUNDARY, interval, rectangle

__all__ = ["BOUNDARY", "interval", "rectangle"]
from .layer import LAYER, layer
from .pile import PILE, pile
from .silo import SILO, silo

__all__ += ["LAYER", "PILE", "SILO", "layer", "pile", "silo"]
