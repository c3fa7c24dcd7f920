"""Built-in CFD-DEM coupler: hosts LIGGGHTS in-process (see `dem_library`) and exchanges data like CFDEMcoupling."""

__all__: list[str] = []
