"""OpenFOAM files of the fluid box, written through foamlib: the blockMeshDict and the volFields.

Cells are listed in blockMesh order for one block (x fastest, then y, then z); the solver's arrays
are (nx, ny, nz) and are flattened in Fortran order. Fields are written in binary (foamlib writes
ASCII lists ~50x slower; OpenFOAM and foamlib read both). p is kinematic ([0 2 -2], as
cfdemSolverPiso's 0/p).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from foamlib import FoamFieldFile, FoamFile

from .boundaries import BC, PATCH_NAMES, Boundaries, Inlet, Outlet, Periodic, Wall

__all__ = ["DIMENSIONS", "blockmesh_dict", "write_field"]

#: Vertex quadruples of each patch of the single hex block (0 1 2 3 4 5 6 7), outward normals.
_PATCH_FACES = {
    "left": (0, 4, 7, 3),
    "right": (2, 6, 5, 1),
    "bottom": (1, 5, 4, 0),
    "top": (3, 7, 6, 2),
    "front": (0, 3, 2, 1),
    "back": (4, 5, 6, 7),
}

#: Dimension sets [mass length time ...] of the written fields.
DIMENSIONS = {
    "U": FoamFile.DimensionSet(length=1, time=-1),
    "Us": FoamFile.DimensionSet(length=1, time=-1),
    "p": FoamFile.DimensionSet(length=2, time=-2),
    "voidfraction": FoamFile.DimensionSet(),
    "Ksl": FoamFile.DimensionSet(mass=1, length=-3, time=-1),
    "rho": FoamFile.DimensionSet(mass=1, length=-3),
}


def blockmesh_dict(shape: tuple[int, int, int], h: float, boundaries: Boundaries | None = None) -> str:
    """system/blockMeshDict for the solver's box (one block; patch types from `boundaries`)."""
    bc = boundaries or Boundaries()
    nx, ny, nz = shape
    L, H, W = nx * h, ny * h, nz * h
    vertices = [(0, 0, 0), (L, 0, 0), (L, H, 0), (0, H, 0), (0, 0, W), (L, 0, W), (L, H, W), (0, H, W)]
    patches = []
    for d in range(3):
        for s in (0, 1):
            name, kind = PATCH_NAMES[d][s], bc.face(d, s)
            entry: dict = (
                {"type": "cyclic", "neighbourPatch": PATCH_NAMES[d][1 - s]} if isinstance(kind, Periodic) else {}
            )
            if not entry:
                entry["type"] = "wall" if isinstance(kind, Wall) else "patch"
            entry["faces"] = [list(_PATCH_FACES[name])]
            patches.append((name, entry))
    text = FoamFile.dumps(
        {
            "FoamFile": {"version": 2.0, "format": "ascii", "class": "dictionary", "object": "blockMeshDict"},
            "vertices": [[float(v) for v in vertex] for vertex in vertices],
            "blocks": ["hex", list(range(8)), [nx, ny, nz], "simpleGrading", [1, 1, 1]],
            "edges": [],
            "boundary": patches,
            "mergePatchPairs": [],
        }
    )
    return text.decode()


def _patch_entry(name: str, bc: BC) -> dict:
    """boundaryField entry of field `name` on a patch with condition `bc` (cfdemSolverPiso's 0/ files)."""
    if isinstance(bc, Periodic):
        return {"type": "cyclic"}
    if name == "U" and isinstance(bc, (Wall, Inlet)):
        return {"type": "fixedValue", "value": np.asarray(bc.velocity, dtype=float)}
    if name == "p" and isinstance(bc, Outlet):
        return {"type": "fixedValue", "value": float(bc.p)}
    if name == "voidfraction" and isinstance(bc, Inlet):
        return {"type": "fixedValue", "value": float(bc.alpha)}
    return {"type": "zeroGradient"}


def write_field(time_dir: Path, name: str, values: np.ndarray, boundaries: Boundaries) -> Path:
    """Write the cell field `values` ((nx, ny, nz) or (nx, ny, nz, 3)) as time_dir/name, a volField.

    Refuses to overwrite an existing file.
    """
    path = time_dir / name
    if path.exists():
        raise FileExistsError(f"{path}: a field is already written there (remove it or write another time)")
    vector = values.ndim == 4
    n = int(np.prod(values.shape[:3]))
    cells = values.transpose(2, 1, 0, 3).reshape(n, 3) if vector else values.transpose(2, 1, 0).reshape(n)
    field = FoamFieldFile(path)
    with field:
        field["FoamFile"] = {
            "version": 2.0,
            "format": "binary",
            "class": "volVectorField" if vector else "volScalarField",
            "location": f'"{time_dir.name}"',
            "object": name,
        }
        field.dimensions = DIMENSIONS[name]
        field.internal_field = np.ascontiguousarray(cells, dtype=float)
        field.boundary_field = {
            PATCH_NAMES[d][s]: _patch_entry(name, boundaries.face(d, s)) for d in range(3) for s in (0, 1)
        }
    return path
