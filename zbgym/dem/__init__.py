"""zbgym's DEM engine: Hertz-Mindlin (no slip) with rolling friction, rigid multi-sphere
clumps and moving walls, stepped by numba kernels. It imports nothing else of zbgym."""
from ._cache import configure as _configure_cache

_configure_cache()  # before any kernel is defined

from .bodies import Body, make_clump, make_sphere, union_mass_properties
from .materials import (Interaction, Material, damping_beta, effective_shear_modulus,
                        effective_youngs_modulus, hertz_contact_time, rayleigh_time_step)
from .model import BodyForces, ContactLaw
from .simulation import EngineConfig, Simulation, SimulationError
from .walls import Cylinder, Plane, Rectangle, Rotation, Translation

__all__ = ["Body", "BodyForces", "ContactLaw", "Cylinder", "EngineConfig", "Interaction", "Material", "Plane", "Rectangle",
           "Rotation", "Simulation", "SimulationError", "Translation", "damping_beta",
           "effective_shear_modulus", "effective_youngs_modulus", "hertz_contact_time",
           "make_clump", "make_sphere", "rayleigh_time_step", "union_mass_properties"]
