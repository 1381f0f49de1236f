"""gsh-dolfinx: Granular Solid Hydrodynamics (Jiang & Liu) in FEniCSx."""

from .params import Parameters
from .validation import ParameterError

__all__ = ["Parameters", "ParameterError"]
__version__ = "0.1.0"
