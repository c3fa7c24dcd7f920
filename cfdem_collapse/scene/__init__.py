"""Scene: what is simulated, in physical units, and what follows from it.

definition (the Scene and its TOML form), scaling (J19's dimensionless groups,
time scales, regimes, stable steps), presets (Table 1's nine cases), physics
(which solvers and force models a scene needs), summary (what `collapse scale`
prints).
"""

from cfdem_collapse.scene.definition import Column, Domain, Fluid, Numerics, Particles, Scene, SceneError
from cfdem_collapse.scene.presets import preset
from cfdem_collapse.scene.scaling import Regime

__all__ = ["Column", "Domain", "Fluid", "Numerics", "Particles", "Regime", "Scene", "SceneError", "preset"]
