"""cfdem_collapse: immersed granular column collapses with LIGGGHTS, OpenFOAM and CFDEMcoupling.

Following Jing, Yang, Kwok & Sobral (2019), Powder Technology 345, 532-543.
The stages, one subpackage each: scene -> case -> run (coupler: the built-in
CFD-DEM engine) -> output -> analysis; study runs many cases. The public
surface is re-exported here.
"""

from importlib.metadata import version

#: The installed distribution's version (pyproject.toml's, tagged v<version> in the repository).
__version__ = version("cfdem_collapse")

from cfdem_collapse.errors import CollapseError  # noqa: E402
from cfdem_collapse.scene import Regime, Scene, SceneError, preset  # noqa: E402

__all__ = ["CollapseError", "Regime", "Scene", "SceneError", "preset", "__version__"]
