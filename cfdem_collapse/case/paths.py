"""Where everything of a case folder lives: the one place for its paths.

    scene.toml          the exact inputs (immutable once rendered)
    manifest.json       versions, commands, wall times, status of the runs
    run.lock            present while a `collapse run` holds the case (host, pid)
    logs/               one log per command
    DEM/                in.liggghts_init (packing), in.liggghts_run (release)
    DEM/post/           packing.restart (packing.checkpoint while it settles), restart/ (run.<step>.restart and the
                        CFDEM checkpoint liggghts.restartCFDEM), dumps/
    CFD/                OpenFOAM case (immersed scenes only)
    post/, figures/     what `collapse analyze` writes
    archive/<time>/     earlier runs' outputs (`collapse run --force`)

Render (the templates get these paths relative to DEM/ or CFD/), the runner,
the built-in coupler and the analysis all read them from here.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from cfdem_collapse.errors import OutputExistsError

__all__ = [
    "ARCHIVE",
    "CFD",
    "CFDEM_CHECKPOINT",
    "CasePaths",
    "DEM",
    "DEM_POST",
    "DUMP_DIR",
    "DUMP_PATTERN",
    "FIGURES",
    "GATE_MESH",
    "LOCK",
    "LOGS",
    "MANIFEST",
    "PACKING",
    "PACKING_CHECKPOINT",
    "POST",
    "RESTART_DIR",
    "RESTART_PATTERN",
    "RESUME_ENV",
    "RUN_OUTPUTS",
    "SCENE",
    "cfd_outputs",
    "from_cfd",
    "from_dem",
    "output_step",
    "require_folder",
]

SCENE = Path("scene.toml")
MANIFEST = Path("manifest.json")
LOCK = Path("run.lock")
LOGS = Path("logs")
DEM = Path("DEM")
CFD = Path("CFD")
DEM_POST = DEM / "post"
DUMP_DIR = DEM_POST / "dumps"
RESTART_DIR = DEM_POST / "restart"
PACKING = DEM_POST / "packing.restart"
#: The packing run's checkpoint while the column settles (removed once PACKING is written).
PACKING_CHECKPOINT = DEM_POST / "packing.checkpoint"
#: The DEM checkpoint cfdemSolverPiso writes at every CFD write time (CFD/constant/liggghtsCommands,
#: CFDEMcoupling's writeLiggghts model); the built-in coupler writes the same file.
CFDEM_CHECKPOINT = RESTART_DIR / "liggghts.restartCFDEM"
#: Release-run restarts: RESTART_DIR / run.<step>.restart.
RESTART_PATTERN = "run.*.restart"
DUMP_PATTERN = "dump.*.liggghts"
#: The plate of a gate lifted at the release (`Column.gate_speed`), an STL file.
GATE_MESH = DEM / "gate.stl"
POST = Path("post")
FIGURES = Path("figures")
ARCHIVE = Path("archive")
#: Environment variable that makes the coupled DEM script start from CFDEM_CHECKPOINT, not the packing.
RESUME_ENV = "CFDEM_COLLAPSE_RESUME"
#: What a run produces (moved to archive/ by --force; the packing and the mesh are kept).
RUN_OUTPUTS = (DUMP_DIR, RESTART_DIR, LOGS, POST, FIGURES, MANIFEST)


def from_dem(path: Path) -> str:
    """A case path as the release script sees it when LIGGGHTS runs in DEM/."""
    return str(path.relative_to(DEM))


def from_cfd(path: Path) -> str:
    """A case path as seen from CFD/, where cfdemSolverPiso (and the built-in coupler) run LIGGGHTS."""
    return str(Path("..") / path)


@dataclass(frozen=True)
class CasePaths:
    """The paths of one case folder."""

    root: Path

    def __truediv__(self, relative: Path | str) -> Path:
        return self.root / relative

    @property
    def scene(self) -> Path:
        return self.root / SCENE

    @property
    def manifest(self) -> Path:
        return self.root / MANIFEST

    @property
    def lock(self) -> Path:
        return self.root / LOCK

    @property
    def logs(self) -> Path:
        return self.root / LOGS

    @property
    def dem(self) -> Path:
        return self.root / DEM

    @property
    def cfd(self) -> Path:
        return self.root / CFD

    @property
    def dumps(self) -> Path:
        return self.root / DUMP_DIR

    @property
    def restart_dir(self) -> Path:
        return self.root / RESTART_DIR

    @property
    def packing(self) -> Path:
        return self.root / PACKING

    @property
    def packing_checkpoint(self) -> Path:
        return self.root / PACKING_CHECKPOINT

    @property
    def cfdem_checkpoint(self) -> Path:
        return self.root / CFDEM_CHECKPOINT

    @property
    def post(self) -> Path:
        return self.root / POST

    @property
    def figures(self) -> Path:
        return self.root / FIGURES

    @property
    def archive(self) -> Path:
        return self.root / ARCHIVE

    def log(self, name: str, attempt: int = 0, suffix: str = ".log") -> Path:
        """logs/<name>.log, or logs/<name>.<attempt>.log for a command run again (resume); ``suffix`` for another
        kind of log (LIGGGHTS' ``.screen``)."""
        return self.logs / f"{name}{f'.{attempt}' if attempt else ''}{suffix}"

    def restarts(self) -> list[Path]:
        """The release run's restart files, oldest first."""
        return sorted(self.restart_dir.glob(RESTART_PATTERN), key=output_step)


def output_step(path: Path) -> int:
    """The DEM step in the name of a release-run restart or dump file (run.<step>.restart, dump.<step>.liggghts)."""
    return int(path.name.split(".")[1])


def require_folder(path: Path, option: str = "--out") -> None:
    """OutputExistsError unless `path` is a folder or can become one: it, or one of its parents, is a file."""
    for place in (path, *path.parents):
        if place.exists() and not place.is_dir():
            where = "is a file" if place == path else f"is inside the file {place}"
            raise OutputExistsError(f"{option} {path} {where}, not a folder: choose another {option}", path=place)


def cfd_outputs(case: Path) -> list[Path]:
    """CFD output: time directories other than 0/, and processor*/ decompositions."""
    cfd = CasePaths(case).cfd
    if not cfd.is_dir():
        return []
    out = []
    for path in cfd.iterdir():
        try:
            is_time = float(path.name) > 0
        except ValueError:
            is_time = False
        if path.is_dir() and (is_time or path.name.startswith("processor") or path.name == "postProcessing"):
            out.append(path)
    return out
