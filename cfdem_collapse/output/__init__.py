"""Output: readers of what a run wrote (LIGGGHTS dumps, OpenFOAM fields, VTK) into arrays and tables.

dumps (LIGGGHTS text dumps), foam_fields (OpenFOAM time directories, foamToVTK,
LIGGGHTS VTK).
"""

__all__: list[str] = []
