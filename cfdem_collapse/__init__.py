"""cfdem_collapse: immersed granular column collapses with LIGGGHTS, OpenFOAM and CFDEMcoupling.

Following Jing, Yang, Kwok & Sobral (2019), Powder Technology 345, 532-543.
The stages, one subpackage each: scene -> case -> run (coupler: the built-in
CFD-DEM engine) -> output -> analysis; study runs many cases. The public
surface is re-exported here.
"""

__version__ = "0.2.0"

from cfdem_collapse.errors import CollapseError  # noqa: E402
from cfdem_collapse.scene import Regime, Scene, SceneError, preset  # noqa: E402

__all__ = ["CollapseError", "Regime", "Scene", "SceneError", "preset", "__version__"]
