"""Fluid output of a case: OpenFOAM fields, foamToVTK and LIGGGHTS VTK files.

Readers, and the library each one rests on:

- OpenFOAM time directories (U, p, voidfraction, ...; ASCII, binary or
  gzipped): foamlib (``FoamFieldFile.internal_field``). Uniform fields
  (``internalField uniform 1``) are broadcast to one value per cell.
- Decomposed cases (``processor*/<time>/``, no reconstructPar): every
  processor's internal field is put back at its global cell index, given by
  ``processor*/constant/polyMesh/cellProcAddressing`` (written by
  decomposePar), so a decomposed field equals the reconstructed one cell by
  cell.
- Cell volumes: computed from the mesh itself (constant/polyMesh points,
  faces, owner, neighbour) by the divergence theorem, see
  :func:`polymesh_cell_volumes`. Chosen over (a) the scene's uniform box,
  (cell_size d_p)^3, which silently assumes the mesh is the rendered one, and
  (b) ``postProcess -func writeCellVolumes``, which needs OpenFOAM at
  analysis time, costs a subprocess per case and writes a field V into the
  time directories of a finished (immutable) case. The mesh files are read
  in milliseconds for the meshes used here (15 000 cells at the paper's
  resolution), and tests check the result against both (a) and (b).
- foamToVTK output (XML ``.vtm``/``.vtu``, the v1912 default, and legacy
  ``.vtk`` from ``foamToVTK -legacy``) and LIGGGHTS ``dump custom/vtk`` files
  (legacy POLYDATA, which meshio cannot read): pyvista, imported on first use.

CFD times are matched to particle frame times by :func:`match_times` (:func:`at_frames` adds a CFD series to a
particle one). The fluid kinetic energies computed from these fields are in cfdem_collapse.analysis.fluid_energy,
the base's excess pore pressure in cfdem_collapse.analysis.pore_pressure.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
from foamlib import FoamFieldFile, FoamFile, FoamFileDecodeError

from cfdem_collapse.errors import FluidOutputError
from cfdem_collapse.output.dumps import Frame, dump_files

if TYPE_CHECKING:  # pyvista is heavy to import: only the VTK readers import it, at call time
    import pyvista

__all__ = [
    "TIME_MATCH_FRACTION",
    "VELOCITY",
    "VOIDFRACTION",
    "FoamTime",
    "at_frames",
    "cell_volumes",
    "cfd_dir",
    "foam_times",
    "foam_vtk_series",
    "has_fluid_output",
    "match_times",
    "polymesh_cell_volumes",
    "processor_dirs",
    "read_field",
    "read_fields",
    "read_foam_vtk",
    "read_internal_field",
    "read_particle_vtk",
    "read_particle_vtk_frames",
    "time_fields",
    "vtk_cell_fields",
]

#: Names of the fluid velocity and voidfraction fields (as cfdemSolverPiso writes them).
VELOCITY = "U"
VOIDFRACTION = "voidfraction"
#: A particle frame and a CFD time directory are the same instant when their
#: times differ by less than this fraction of the DEM step: CFD times are whole
#: multiples of the coupling interval (cfdem_collapse.case.cfd.cfd_plan), written with 12
#: significant digits, so real matches differ by ~1e-12 of the time.
TIME_MATCH_FRACTION = 0.5

#: Components per cell of each OpenFOAM volume field class.
_COMPONENTS = {"Scalar": 1, "Vector": 3, "SphericalTensor": 1, "SymmTensor": 6, "Tensor": 9}
_PROCESSOR = re.compile(r"processor(\d+)$")
_N_CELLS = re.compile(r"nCells:\s*(\d+)")


# --- case layout --------------------------------------------------------------


def cfd_dir(case: Path | str) -> Path:
    """The OpenFOAM case of a case folder: case/CFD, or `case` itself if it is an OpenFOAM case."""
    case = Path(case)
    if (case / "CFD").is_dir():
        return case / "CFD"
    if (case / "system").is_dir() or (case / "constant").is_dir():
        return case
    raise FluidOutputError(f"{case} has no CFD/ folder and is not an OpenFOAM case")


def processor_dirs(cfd: Path) -> list[Path]:
    """processor0, processor1, ... of a decomposed case, in rank order ([] if not decomposed)."""
    found = [(int(m.group(1)), p) for p in cfd.glob("processor*") if p.is_dir() and (m := _PROCESSOR.match(p.name))]
    return [p for _, p in sorted(found)]


@dataclass(frozen=True)
class FoamTime:
    """One written time: its value (s), directory name, and whether it lives in processor*/ only."""

    time: float
    name: str
    decomposed: bool


def _time_dirs(root: Path, field: str) -> dict[str, float]:
    out = {}
    for path in root.iterdir() if root.is_dir() else ():
        try:
            value = float(path.name)
        except ValueError:
            continue
        if path.is_dir() and ((path / field).is_file() or (path / f"{field}.gz").is_file()):
            out[path.name] = value
    return out


def foam_times(cfd: Path, field: str = VELOCITY) -> list[FoamTime]:
    """Times of a case that hold `field`, in time order, serial and decomposed.

    A time written at the top level (serial run, or reconstructPar) is read
    from there; a time found only in processor0/ is read from processor*/
    (decomposed run without reconstructPar). A decomposed time must exist in
    every processor directory.
    """
    serial = _time_dirs(cfd, field)
    times = [FoamTime(value, name, False) for name, value in serial.items()]
    procs = processor_dirs(cfd)
    if procs:
        for name, value in _time_dirs(procs[0], field).items():
            if name in serial:
                continue
            missing = [p.name for p in procs[1:] if name not in _time_dirs(p, field)]
            if missing:
                raise FluidOutputError(f"{cfd}: time {name} has {field} in processor0 but not in {missing}")
            times.append(FoamTime(value, name, True))
    return sorted(times, key=lambda t: t.time)


def has_fluid_output(case: Path | str) -> bool:
    """True if the case has CFD output: a time after the start holding U (0/ alone is only the initial state)."""
    try:
        cfd = cfd_dir(case)
    except FluidOutputError:
        return False
    return any(t.time > 0 for t in foam_times(cfd))


def time_fields(
    cfd: Path, names: Sequence[str], on_torn: Callable[[str], None] | None = None
) -> Iterator[tuple[FoamTime, dict[str, np.ndarray]]]:
    """Fields `names` at every time of `cfd` that holds names[0], in time order (`read_field`).

    A time that has names[0] but not another of them is an error (cfdemSolverPiso and the built-in coupler write
    them together). With `on_torn`, a last time whose files are incomplete (a run killed, or still running, while
    it wrote them) is left out and `on_torn` told why; without it, it is an error.
    """
    times = foam_times(cfd, names[0])
    for time in times:
        try:
            fields = {names[0]: read_field(cfd, names[0], time)}
            for name in names[1:]:
                try:
                    fields[name] = read_field(cfd, name, time)
                except FileNotFoundError:
                    raise FluidOutputError(f"{cfd}: time {time.name} has {names[0]} but no {name}") from None
        except FluidOutputError as error:
            if on_torn is None or time is not times[-1]:
                raise
            on_torn(f"skipped the incomplete CFD time {time.name}: {error}")
            continue
        yield time, fields


def at_frames(table: pd.DataFrame, per_time: pd.DataFrame, tolerance: float) -> pd.DataFrame:
    """`table` (a particle series with column t) with the columns of `per_time` (a CFD series with column t) added,
    each frame taking the CFD time within `tolerance` of its own (NaN where there is none, `match_times`)."""
    index = match_times(table["t"].to_numpy(), per_time["t"].to_numpy(), tolerance)
    out = table.copy()
    for column in per_time.columns.drop("t"):
        values = per_time[column].to_numpy()
        out[column] = np.where(index >= 0, values[np.maximum(index, 0)], math.nan)
    return out


def match_times(frame_times: np.ndarray, cfd_times: np.ndarray, tolerance: float) -> np.ndarray:
    """Index into cfd_times of the time nearest each frame time, -1 where none lies within `tolerance`."""
    frame_times, cfd_times = np.asarray(frame_times, float), np.asarray(cfd_times, float)
    if len(cfd_times) == 0:
        return np.full(len(frame_times), -1)
    distance = np.abs(frame_times[:, None] - cfd_times[None, :])  # frames x CFD times: both a few hundred
    nearest = np.argmin(distance, axis=1)
    return np.where(distance[np.arange(len(frame_times)), nearest] <= tolerance, nearest, -1)


# --- mesh ---------------------------------------------------------------------


def _polymesh(root: Path) -> Path:
    return root / "constant" / "polyMesh"


def _cell_count(polymesh: Path) -> int:
    """Cells of a polyMesh (cached per owner file and modification time)."""
    owner = polymesh / "owner"
    return _cell_count_of(owner, owner.stat().st_mtime_ns)


@lru_cache(maxsize=64)
def _cell_count_of(owner_file: Path, _mtime: int) -> int:
    polymesh = owner_file.parent
    note = str(_header(FoamFile(polymesh / "owner")).get("note", ""))
    if match := _N_CELLS.search(note):
        return int(match.group(1))
    owner = np.asarray(FoamFile(polymesh / "owner")[None])
    neighbour = np.asarray(FoamFile(polymesh / "neighbour")[None])
    return int(max(owner.max(), neighbour.max(initial=-1))) + 1


def _compact_faces(faces: object) -> tuple[np.ndarray, np.ndarray]:
    """(offsets, labels) of a faceList (ASCII: list of arrays) or faceCompactList (binary: two arrays)."""
    if isinstance(faces, tuple) and len(faces) == 2:
        return np.asarray(faces[0], dtype=np.int64), np.asarray(faces[1], dtype=np.int64)
    sizes = np.fromiter((len(f) for f in faces), dtype=np.int64)  # type: ignore[attr-defined]
    offsets = np.concatenate([[0], np.cumsum(sizes)])
    labels = np.concatenate([np.asarray(f, dtype=np.int64) for f in faces])  # type: ignore[attr-defined]
    return offsets, labels


def polymesh_cell_volumes(polymesh: Path) -> np.ndarray:
    """Cell volumes (m^3) of an OpenFOAM polyMesh folder, in cell order.

    Divergence theorem, V_c = 1/3 sum over the faces of c of +-(x . n) dA:
    each face is split into triangles (a, b_k, b_k+1) around the mean a of
    its vertices, whose contribution (a + b + c)/3 . ((b - a) x (c - a))/2 is
    exact for a triangle; faces point out of their owner (OpenFOAM's rule), so
    they count + for the owner and - for the neighbour. Exact for planar
    faces, and consistent (volumes add up to the enclosed volume) for warped
    ones. Coordinates are taken relative to the mesh's first point to avoid
    cancellation far from the origin.
    """
    points = np.asarray(FoamFile(polymesh / "points")[None], dtype=np.float64)
    offsets, labels = _compact_faces(FoamFile(polymesh / "faces")[None])
    owner = np.asarray(FoamFile(polymesh / "owner")[None], dtype=np.int64)
    neighbour = np.asarray(FoamFile(polymesh / "neighbour")[None], dtype=np.int64)
    n_cells = _cell_count(polymesh)
    points = points - points[0]
    sizes = np.diff(offsets)
    face_of = np.repeat(np.arange(len(sizes)), sizes)
    centre = np.add.reduceat(points[labels], offsets[:-1], axis=0) / sizes[:, None]
    following = np.arange(1, len(labels) + 1)
    following[offsets[1:] - 1] = offsets[:-1]  # the last vertex of a face wraps to its first
    a, b, c = centre[face_of], points[labels], points[labels[following]]
    per_triangle = np.einsum("ij,ij->i", a + b + c, np.cross(b - a, c - a)) / 18.0
    per_face = np.bincount(face_of, per_triangle, minlength=len(sizes))
    volumes = np.bincount(owner, per_face[: len(owner)], minlength=n_cells)
    volumes -= np.bincount(neighbour, per_face[: len(neighbour)], minlength=n_cells)
    return volumes


def _cell_proc_addressing(processor: Path) -> np.ndarray:
    """Global index of each local cell of a processor mesh (cached per file and modification time)."""
    path = _polymesh(processor) / "cellProcAddressing"
    if not path.is_file():
        raise FluidOutputError(f"{path} is missing: decompose with decomposePar, which writes it")
    return _read_labels(path, path.stat().st_mtime_ns)


@lru_cache(maxsize=64)
def _read_labels(path: Path, _mtime: int) -> np.ndarray:
    labels = np.asarray(FoamFile(path)[None], dtype=np.int64)
    labels.flags.writeable = False
    return labels


def _global_cell_count(cfd: Path, procs: Sequence[Path]) -> int:
    if (_polymesh(cfd) / "owner").is_file():
        return _cell_count(_polymesh(cfd))
    return sum(len(_cell_proc_addressing(p)) for p in procs)


def _assemble(cfd: Path, pieces: Iterable[tuple[Path, np.ndarray]]) -> np.ndarray:
    """Global-order array from (processor dir, local array) pieces, via cellProcAddressing."""
    procs, parts = zip(*pieces, strict=True)
    n_cells = _global_cell_count(cfd, procs)
    out = np.full((n_cells, *parts[0].shape[1:]), np.nan)
    seen = np.zeros(n_cells, dtype=bool)
    for proc, part in zip(procs, parts, strict=True):
        index = _cell_proc_addressing(proc)
        if len(index) != len(part):
            raise FluidOutputError(f"{proc}: {len(part)} cell values for {len(index)} cells")
        out[index] = part
        seen[index] = True
    if not seen.all():
        raise FluidOutputError(f"{cfd}: the processor meshes cover {seen.sum()} of {n_cells} cells")
    return out


def cell_volumes(cfd: Path, decomposed: bool = False) -> np.ndarray:
    """Cell volumes (m^3) in global cell order, from constant/polyMesh or from processor*/constant/polyMesh."""
    if not decomposed:
        return polymesh_cell_volumes(_polymesh(cfd))
    return _assemble(cfd, ((p, polymesh_cell_volumes(_polymesh(p))) for p in processor_dirs(cfd)))


# --- fields -------------------------------------------------------------------


def _header(file: FoamFile) -> Mapping[str, object]:
    """The FoamFile header dictionary of an OpenFOAM file."""
    header = file["FoamFile"]
    if not isinstance(header, Mapping):
        raise FluidOutputError(f"{file.path}: no FoamFile header dictionary")
    return header


def _components(file: FoamFieldFile) -> int:
    kind = str(_header(file).get("class"))
    match = re.fullmatch(r"vol(\w+)Field", kind)
    if not match or match.group(1) not in _COMPONENTS:
        raise FluidOutputError(f"{file.path}: class {kind!r} is not a volume field")
    return _COMPONENTS[match.group(1)]


def _require_complete(path: Path) -> None:
    """FluidOutputError for an ASCII field file cut while it was written (a killed run, a full disk): its
    brackets do not close. Checked here because foamlib's parser (1.7) takes exponential time to refuse
    such a file (2 kB of a cut 14 kB U file: no answer in 20 s)."""
    data = path.read_bytes()
    if b"binary" in data[:4096]:  # a binary list may hold any byte
        return
    if data.count(b"(") != data.count(b")") or data.count(b"{") != data.count(b"}"):
        raise FluidOutputError(f"{path}: incomplete (its brackets do not close): cut while it was written")


def read_internal_field(path: Path, n_cells: int | None = None) -> np.ndarray:
    """Internal field of one OpenFOAM field file: (n_cells,) for scalars, (n_cells, k) otherwise.

    A uniform field is broadcast to `n_cells` values (read from the case's
    owner file when not given). ASCII, binary and .gz files are read by foamlib.
    """
    path = Path(path)
    if not path.is_file() and path.with_name(path.name + ".gz").is_file():
        path = path.with_name(path.name + ".gz")
    if path.suffix != ".gz":
        _require_complete(path)
    file = FoamFieldFile(path)
    try:
        k = _components(file)
        values = np.asarray(file.internal_field, dtype=np.float64)
    except FoamFileDecodeError as error:  # a binary file cut while it was written (the ASCII check cannot see it)
        line = str(error).splitlines()[0]
        raise FluidOutputError(f"{path}: incomplete or not a field file ({line}): cut while it was written?") from None
    if values.ndim == (0 if k == 1 else 1):  # uniform
        if n_cells is None:
            root = path.parent.parent
            n_cells = _cell_count(_polymesh(root))
        values = np.broadcast_to(values, (n_cells,) if k == 1 else (n_cells, k)).copy()
    if values.shape[1:] != (() if k == 1 else (k,)):
        raise FluidOutputError(f"{path}: internal field of shape {values.shape} for a {k}-component field")
    return values


def read_field(cfd: Path, name: str, time: FoamTime) -> np.ndarray:
    """Field `name` at `time` in global cell order, from the top level or assembled from processor*/."""
    if not time.decomposed:
        return read_internal_field(cfd / time.name / name)
    pieces = [
        (proc, read_internal_field(proc / time.name / name, len(_cell_proc_addressing(proc))))
        for proc in processor_dirs(cfd)
    ]
    return _assemble(cfd, pieces)


def read_fields(cfd: Path, time: FoamTime, names: Iterable[str] = ("U", "p", VOIDFRACTION)) -> dict[str, np.ndarray]:
    """Several fields at one time (see :func:`read_field`)."""
    return {name: read_field(cfd, name, time) for name in names}


# --- foamToVTK output ---------------------------------------------------------


def read_foam_vtk(path: Path | str) -> pyvista.UnstructuredGrid:
    """Internal mesh of a foamToVTK file: XML multiblock (.vtm: its 'internal' block), .vtu, or legacy .vtk.

    foamToVTK (v1912) writes cells in OpenFOAM's cell order (hexahedra are not
    decomposed), points and cell data in single precision (Float32).
    """
    import pyvista

    data: pyvista.DataSet | pyvista.MultiBlock | None = pyvista.read(str(path))
    if isinstance(data, pyvista.MultiBlock):
        if "internal" not in data.keys():  # noqa: SIM118 (MultiBlock.__contains__ tests blocks, not names)
            raise FluidOutputError(f"{path}: multiblock without an 'internal' block: {data.keys()}")
        data = data["internal"]
    if not isinstance(data, pyvista.UnstructuredGrid):
        raise FluidOutputError(f"{path}: {type(data).__name__}, expected foamToVTK's unstructured grid")
    return data


def vtk_cell_fields(mesh: pyvista.DataSet) -> dict[str, np.ndarray]:
    """Cell data of a VTK mesh as float64 arrays ((n_cells,) or (n_cells, k))."""
    return {name: np.asarray(mesh.cell_data[name], dtype=np.float64) for name in mesh.cell_data}


def foam_vtk_series(vtk_dir: Path | str) -> list[tuple[float, Path]]:
    """(time, file) of the internal-mesh files of a foamToVTK folder, in time order.

    Times come from the ``<case>.vtm.series`` / ``<case>.vtk.series`` index
    that foamToVTK writes (full precision; the files' own TimeValue is Float32).
    v1912's legacy index names its files "_<index>" instead of
    "<case>_<index>.vtk"; such names are completed from the index's own name.
    """
    vtk_dir = Path(vtk_dir)
    out = []
    for index in sorted(vtk_dir.glob("*.series")):
        base, extension = Path(index.stem).stem, Path(index.stem).suffix  # CFD.vtk.series -> CFD, .vtk
        for entry in json.loads(index.read_text())["files"]:
            path = vtk_dir / entry["name"]
            if not path.is_file() and (vtk_dir / f"{base}{entry['name']}{extension}").is_file():
                path = vtk_dir / f"{base}{entry['name']}{extension}"
            if not path.is_file():
                raise FluidOutputError(f"{index}: lists {entry['name']!r}, which is not in {vtk_dir}")
            out.append((float(entry["time"]), path))
    if not out:
        raise FluidOutputError(f"{vtk_dir}: no *.series index (is it a foamToVTK folder?)")
    return sorted(out, key=lambda item: item[0])


# --- LIGGGHTS dump custom/vtk -------------------------------------------------

_STEP = re.compile(r"(\d+)(?!.*\d)")


def _step_of(path: Path) -> int:
    match = _STEP.search(path.name)
    if match is None:
        raise FluidOutputError(f"{path}: no step number in the file name")
    return int(match.group(1))


def _bounding_box(path: Path) -> Path:
    stem, _, step = path.stem.rpartition("_")
    return path.with_name(f"{stem}_boundingBox_{step}{path.suffix}")


def read_particle_vtk(path: Path | str) -> Frame:
    """One LIGGGHTS `dump custom/vtk` file as a dump Frame (columns named as in `dump custom`).

    Points become x, y, z; scalar point arrays keep their names (id, type,
    radius, ...); 3-component arrays v, f, omega become vx vy vz, fx fy fz, ....
    The step is the last number in the file name (the dump's '*'); the box is
    read from the companion <prefix>_boundingBox_<step> file that LIGGGHTS
    writes, or is the particles' bounds if it is absent. LIGGGHTS writes the
    points in single precision ('POINTS n float'), the other arrays as declared.
    """
    import pyvista

    path = Path(path)
    data = pyvista.read(str(path))
    columns: list[str] = ["x", "y", "z"]
    arrays: list[np.ndarray] = [np.asarray(data.points, dtype=np.float64)]
    for name in data.point_data:
        values = np.asarray(data.point_data[name], dtype=np.float64)
        if values.ndim == 1:
            columns.append(name)
            arrays.append(values[:, None])
        elif values.shape[1] == 3:
            columns += [f"{name}x", f"{name}y", f"{name}z"]
            arrays.append(values)
        else:
            columns += [f"{name}[{i + 1}]" for i in range(values.shape[1])]
            arrays.append(values)
    box_file = _bounding_box(path)
    bounds = pyvista.read(str(box_file)).bounds if box_file.is_file() else data.bounds
    box = np.asarray(bounds, dtype=np.float64).reshape(3, 2)
    values = np.hstack(arrays) if len(data.points) else np.empty((0, len(columns)))
    return Frame(_step_of(path), box, tuple(columns), values)


def read_particle_vtk_frames(folder: Path | str, pattern: str = "*.vtk") -> Iterator[Frame]:
    """Frames of a folder of `dump custom/vtk` files, in step order (boundingBox companions skipped)."""
    for path in dump_files(folder, pattern):
        if "_boundingBox_" not in path.name:
            yield read_particle_vtk(path)
