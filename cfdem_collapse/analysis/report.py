"""Post-process a case folder: dumps (+ CFD fields) -> post/series.csv, post/profiles.csv, figures/*.png."""

from __future__ import annotations

from pathlib import Path

from cfdem_collapse.analysis import figures
from cfdem_collapse.analysis.series import series
from cfdem_collapse.case.paths import CasePaths
from cfdem_collapse.errors import MissingFileError
from cfdem_collapse.output.dumps import read_frames
from cfdem_collapse.output.foam_fields import merge_fluid_energies
from cfdem_collapse.scene.definition import Scene


def analyze_case(case: Path) -> tuple[Path, list[Path]]:
    """Analyse the particle dumps of a case; returns the series file and the figures.

    Where the case has CFD output, series.csv also gets the fluid energies
    Ekx_f, Eky_f at the frame times (fluid.merge_fluid_energies).
    """
    case_paths = CasePaths(case)
    if not case_paths.scene.exists():
        raise MissingFileError(f"{case} is not a case folder (no scene.toml)", path=case_paths.scene)
    scene = Scene.load(case_paths.scene)
    table, profiles = series(read_frames(case_paths.dumps), scene)
    table = merge_fluid_energies(table, case, scene)
    post = case_paths.post
    post.mkdir(exist_ok=True)
    table.to_csv(post / "series.csv", index=False)
    profiles.to_csv(post / "profiles.csv", index=False)
    return post / "series.csv", figures.draw(table, profiles, scene, case_paths.figures)
