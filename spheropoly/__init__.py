"""spheropoly: 2D discrete-element simulation of granular media with spheropolygon grains.

>>> import spheropoly as sp
>>> cow = sp.shapes.load("cow")
>>> cow.n_vertices > 30
True
"""

from . import shapes
from .errors import ConfigError, ShapeError, SimulationError, SpheropolyError
from .model import ContactModel
from .simulation import Simulation

__version__ = "0.1.0"

__all__ = ["shapes", "ContactModel", "Simulation", "SpheropolyError", "ShapeError", "ConfigError",
           "SimulationError",
           "__version__"]
