"""cfdem_collapse: immersed granular column collapses with LIGGGHTS, OpenFOAM and CFDEMcoupling.

Following Jing, Yang, Kwok & Sobral (2019), Powder Technology 345, 532-543.
The public surface is re-exported here; see the modules for the physics.
"""

__version__ = "0.1.0"

from cfdem_collapse.scaling import Regime  # noqa: E402
from cfdem_collapse.scene import Scene, SceneError  # noqa: E402
from cfdem_collapse.presets import preset  # noqa: E402

__all__ = ["Regime", "Scene", "SceneError", "preset", "__version__"]
