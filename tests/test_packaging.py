"""The built wheel is complete: installed without the source checkout, it renders cases.

The wheel is built from this checkout (pip wheel, hatchling), installed with
pip into a private folder (not editable), and run from a folder outside the
repository with only that folder on PYTHONPATH, so the checkout's templates
cannot stand in for the packaged ones.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

import cfdem_collapse
from cfdem_collapse.case.render import render_case
from cfdem_collapse.scene import presets

REPO = Path(__file__).resolve().parents[1]
TEMPLATES = REPO / "case_templates"


def pip(*args: str) -> None:
    """pip of the test environment, without dependencies (they are installed already)."""
    result = subprocess.run(
        [sys.executable, "-m", "pip", *args, "--no-deps", "--quiet"], capture_output=True, text=True, timeout=600
    )
    assert result.returncode == 0, result.stderr[-3000:]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    pip("wheel", "--wheel-dir", str(out), str(REPO))
    (built,) = out.glob("cfdem_collapse-*.whl")
    return built


@pytest.fixture(scope="module")
def installed(wheel: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    target = tmp_path_factory.mktemp("site")
    pip("install", "--target", str(target), str(wheel))
    return target


def from_install(site: Path, cwd: Path, *args: str) -> subprocess.CompletedProcess[str]:
    """python ARGS with only the installed wheel importable as cfdem_collapse, run outside the repository."""
    env = {**os.environ, "PYTHONPATH": str(site)}
    return subprocess.run([sys.executable, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


@pytest.mark.build
def test_wheel_holds_every_template(wheel: Path) -> None:
    names = set(zipfile.ZipFile(wheel).namelist())
    templates = [p.relative_to(TEMPLATES).as_posix() for p in TEMPLATES.rglob("*") if p.is_file()]
    assert len(templates) >= 20
    missing = [t for t in templates if f"cfdem_collapse/case_templates/{t}" not in names]
    assert not missing
    assert "cfdem_collapse/py.typed" in names


@pytest.mark.build
def test_installed_wheel_renders_the_same_case(installed: Path, tmp_path: Path) -> None:
    where = from_install(installed, tmp_path, "-c", "import cfdem_collapse; print(cfdem_collapse.__file__)")
    assert where.returncode == 0, where.stderr
    assert Path(where.stdout.strip()).is_relative_to(installed)  # not the editable checkout

    version = from_install(installed, tmp_path, "-m", "cfdem_collapse.cli", "--version")
    assert version.stdout.strip() == f"cfdem_collapse {cfdem_collapse.__version__}"

    result = from_install(
        installed, tmp_path, "-m", "cfdem_collapse.cli", "render", "--regime", "inertial", "--size", "M", "--out", "IM"
    )
    assert result.returncode == 0, result.stderr
    reference = tmp_path / "reference"
    render_case(presets.preset("inertial", "M"), reference)

    def files(case: Path) -> dict[str, str]:
        return {p.relative_to(case).as_posix(): p.read_text() for p in case.rglob("*") if p.is_file()}

    rendered = files(tmp_path / "IM")
    assert "CFD/constant/couplingProperties" in rendered and "DEM/in.liggghts_run" in rendered
    assert rendered == files(reference)
    assert os.access(tmp_path / "IM" / "Allrun", os.X_OK)


def test_the_package_reports_the_version_of_pyproject() -> None:
    """`__version__` is read from the installed metadata, which pyproject.toml's version sets."""
    pyproject = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())
    assert cfdem_collapse.__version__ == pyproject["project"]["version"]
