"""springmesh: deformable Mass-Spring-Damper materials made of native physics-engine primitives.

Layers: ``topology`` (pure arrays) -> ``scene`` (material, pins, loads) -> ``engines``
(build a simulation: ``step``, state arrays) -> ``measure`` (pure functions of state).
"""

from springmesh.errors import ParameterError, SimulationError, SpringmeshError
from springmesh.material import Material
from springmesh.topology import Topology, beehive, grid, multilayer

__version__ = "0.1.0"

__all__ = [
    "Material",
    "ParameterError",
    "SimulationError",
    "SpringmeshError",
    "Topology",
    "beehive",
    "grid",
    "multilayer",
]
