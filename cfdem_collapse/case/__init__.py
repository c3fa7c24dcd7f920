"""Case: a scene rendered into a self-describing folder (scene.toml, DEM/, CFD/, Allrun).

render (the DEM scripts and the whole case), cfd (the OpenFOAM / CFDEMcoupling
dictionaries), templates (the Jinja2 environment over case_templates/).
"""

from cfdem_collapse.case.render import render_case

__all__ = ["render_case"]
