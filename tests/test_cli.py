"""The one error path of `collapse`: every expected failure is one line `error: ...`, status 2, no traceback,
and a refused command (or a dry run) writes nothing."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

import cfdem_collapse
import cfdem_collapse.cli
from cfdem_collapse.case.cfd import processor_grid
from cfdem_collapse.errors import (
    CaseExistsError,
    CfdCaseError,
    CollapseError,
    DumpFormatError,
    FluidOutputError,
    LockError,
    MissingFileError,
    RunError,
    SceneError,
)
from cfdem_collapse.output.dumps import read_frames
from cfdem_collapse.scene import presets
from cfdem_collapse.scene.definition import Scene
from tests.conftest import collapse


def invoke(*args: str) -> tuple[int, str]:
    result = CliRunner().invoke(cfdem_collapse.cli.app, list(args))
    return result.exit_code, result.output


def one_error_line(output: str) -> str:
    lines = output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), output
    assert "Traceback" not in output
    return lines[0]


def test_version() -> None:
    status, output = invoke("--version")
    assert status == 0 and output.strip() == f"cfdem_collapse {cfdem_collapse.__version__}"


def test_errors_subclass_the_standard_ones() -> None:
    for error, standard in (
        (SceneError, ValueError),
        (CfdCaseError, ValueError),
        (DumpFormatError, ValueError),
        (FluidOutputError, ValueError),
        (MissingFileError, FileNotFoundError),
        (CaseExistsError, FileExistsError),
        (RunError, RuntimeError),
        (LockError, RunError),
    ):
        assert issubclass(error, CollapseError) and issubclass(error, standard), error


def test_scene_errors_carry_field_value_limit(tmp_path: Path) -> None:
    with pytest.raises(SceneError) as info:
        presets.preset("inertial", "M").replace(particles={"d_p": -1.0})
    assert (info.value.field, info.value.value, info.value.limit) == ("particles.d_p", -1.0, "must be > 0")
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n[particles]\nd_p = 1e-3\nrho_p = \n')
    with pytest.raises(SceneError) as info:
        Scene.load(bad)
    assert (info.value.path, info.value.line, info.value.column) == (bad, 4, 9)
    with pytest.raises(CfdCaseError, match="numerics.n_procs = 7: .* 7 parts but the mesh has only 5 cells"):
        processor_grid(7, (5, 5, 5))
    with pytest.raises(MissingFileError, match="no dump files"):
        next(read_frames(tmp_path))


@pytest.mark.solver
def test_missing_scene_file_no_traceback(tmp_path: Path) -> None:
    result = collapse("render", "--scene", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "c"))
    assert result.returncode == 2
    line = one_error_line(result.stderr)
    assert "nope.toml does not exist" in line
    assert not (tmp_path / "c").exists()


def test_toml_syntax_error_names_line_and_column(tmp_path: Path) -> None:
    scene = tmp_path / "broken.toml"
    scene.write_text("[particles]\nd_p = 1e-3\nrho_p 2650\n")
    status, output = invoke("render", "--scene", str(scene), "--out", str(tmp_path / "c"))
    assert status == 2
    line = one_error_line(output)
    assert "broken.toml" in line and "line 3, column 7" in line
    assert not (tmp_path / "c").exists()


def test_wrong_type_names_field_and_expected_type(tmp_path: Path) -> None:
    scene = tmp_path / "typed.toml"
    scene.write_text('[particles]\nd_p = "one"\n')
    status, output = invoke("run", "--scene", str(scene), "--out", str(tmp_path / "c"))
    assert status == 2
    line = one_error_line(output)
    assert "particles.d_p = 'one': expected float, got str" in line
    scene.write_text("[numerics]\nn_procs = 1.5\n")
    status, output = invoke("render", "--scene", str(scene), "--out", str(tmp_path / "c"))
    assert status == 2 and "numerics.n_procs = 1.5: expected int" in one_error_line(output)
    assert not (tmp_path / "c").exists()


@pytest.mark.parametrize(
    ("args", "fragments"),
    [
        (["run", "--regime", "free-fall", "--size", "M", "--np", "0"], ["'--np'", "greater than or equal to 1"]),
        (["render", "--regime", "inertial", "--size", "M", "--resolution", "2"], ["'--resolution'", "equal to 4"]),
        (["run", "--regime", "turbulent", "--size", "M"], ["'--regime'", "'turbulent' is not one of"]),
        (["render", "--regime", "inertial", "--size", "XL"], ["'--size'", "'XL' is not one of 'L', 'M', 'S'"]),
        (["run", "--regime", "inertial", "--size", "M", "--engine", "fast"], ["'--engine'", "'builtin'"]),
        (["scale", "--format", "yaml"], ["'--format'", "'table', 'json'"]),
        (["run", "--regime", "free-fall", "--size", "M", "--fidelity", "5"], ["--fidelity = '5'", "<N>pct"]),
        (
            ["run", "--regime", "free-fall", "--size", "M", "--fidelity", "5pct", "--resolution", "12"],
            ["--fidelity chooses", "--resolution"],
        ),
        (["run", "--regime", "free-fall", "--fidelity", "5pct"], ["--fidelity needs --regime and --size"]),
    ],
)
def test_bad_options_are_one_line(tmp_path: Path, args: list[str], fragments: list[str]) -> None:
    status, output = invoke(*args, *([] if args[0] == "scale" else ["--out", str(tmp_path / "c")]))
    assert status == 2
    line = one_error_line(output)
    for fragment in fragments:
        assert fragment in line
    assert not (tmp_path / "c").exists()


def test_help_lists_the_choices() -> None:
    status, output = invoke("run", "--help")
    assert status == 0
    for choice in ("free-fall|inertial|viscous", "L|M|S", "auto|liggghts|cfdem|builti"):
        assert choice in output


def test_render_refuses_oversized_n_procs_and_writes_nothing(tmp_path: Path) -> None:
    scene = tmp_path / "wide.toml"
    scene.write_text(presets.preset("inertial", "M").replace(numerics={"n_procs": 53}).to_toml())
    for verb in ("render", "run"):
        status, output = invoke(verb, "--scene", str(scene), "--out", str(tmp_path / "c"))
        assert status == 2
        assert "numerics.n_procs = 53" in one_error_line(output)
        assert not (tmp_path / "c").exists()


def test_refused_run_of_a_preset_writes_nothing(tmp_path: Path) -> None:
    # the built-in coupler splits LIGGGHTS along the periodic width: at most nz = W / cell = 5 ranks here
    status, output = invoke(
        "run", "--regime", "inertial", "--size", "M", "--engine", "builtin", "--np", "6", "--out", str(tmp_path / "c")
    )
    assert status == 2 and "--np = 6" in one_error_line(output) and "nz = 5" in one_error_line(output)
    assert not (tmp_path / "c").exists()


def test_dry_run_of_a_preset_writes_nothing(tmp_path: Path) -> None:
    case = tmp_path / "IM"
    status, output = invoke("run", "--regime", "inertial", "--size", "M", "--out", str(case), "--dry-run")
    assert status == 0, output
    assert output.startswith("engine: ") and "in.liggghts_init" in output
    assert not case.exists()


def test_render_refuses_another_scene_in_the_case(tmp_path: Path) -> None:
    case = tmp_path / "c"
    assert invoke("render", "--regime", "inertial", "--size", "M", "--out", str(case))[0] == 0
    before = {p: p.read_bytes() for p in case.rglob("*") if p.is_file()}
    status, output = invoke("render", "--regime", "viscous", "--size", "M", "--out", str(case))
    assert status == 2 and "holds a different scene" in one_error_line(output)
    assert {p: p.read_bytes() for p in case.rglob("*") if p.is_file()} == before


def test_fidelity_falls_back_to_the_reference_when_no_cheaper_member_is_within_it(tmp_path: Path) -> None:
    """The committed viscous study: no cheaper member is within 5% of its reference, so 5pct runs the reference's
    settings and says so; a looser tolerance takes the cheapest member within it."""
    from cfdem_collapse.scene.scaling import Regime
    from cfdem_collapse.study.fidelity import choose, results_for

    study = results_for(Regime.VISCOUS)
    strict = choose(study, 0.05)
    reference = strict.reference
    assert strict.member == reference and strict.error == 0 and strict.cost_fraction == 1
    status, output = invoke("run", "--regime", "viscous", "--size", "M", "--fidelity", "5pct", "--out",
                            str(tmp_path / "V"), "--dry-run")  # fmt: skip
    assert status == 0, output
    assert f"from member {reference} of" in output and "the study's reference: none of its cheaper" in output
    loose = choose(study, 0.10)
    assert loose.member != reference and 0.05 < loose.error <= 0.10 and loose.cost_fraction < 1
    status, output = invoke("run", "--regime", "viscous", "--size", "M", "--fidelity", "10pct", "--out",
                            str(tmp_path / "V"), "--dry-run")  # fmt: skip
    assert status == 0 and f"from member {loose.member} of" in output, output
    assert not (tmp_path / "V").exists()


@pytest.mark.parametrize("regime", ["free-fall", "inertial"])
def test_fidelity_runs_the_committed_studys_cheapest_settings(regime: str, tmp_path: Path) -> None:
    """`--fidelity 5pct` takes the member studies/results/accuracy_cost_<regime>/ found, carried to size S."""
    from cfdem_collapse.scene.scaling import Regime
    from cfdem_collapse.study.fidelity import choose, results_for

    choice = choose(results_for(Regime(regime)), 0.05)
    assert choice.error <= 0.05 and choice.cost_fraction < 1
    status, output = invoke("run", "--regime", regime, "--size", "S", "--fidelity", "10pct", "--out",
                            str(tmp_path / "S"), "--dry-run")  # fmt: skip
    assert status == 0 and "in.liggghts_init" in output and not (tmp_path / "S").exists(), output


@pytest.mark.parametrize("regime", ["free-fall", "inertial"])
def test_fidelity_takes_the_resolution_the_committed_convergence_study_found(regime: str, tmp_path: Path) -> None:
    """Where a committed convergence study extrapolates, `--fidelity 5pct` runs the resolution from which its
    convergence.csv finds every member within 5% of the extrapolated value of each quantity that has one."""
    from cfdem_collapse.scene import presets
    from cfdem_collapse.scene.scaling import Regime, similar_youngs_modulus
    from cfdem_collapse.study.fidelity import CONVERGED_QUANTITIES, ladders
    from cfdem_collapse.study.spec import load_spec

    studies = [study for study in ladders(Regime(regime)) if _needed(study) is not None]
    assert studies, f"no committed convergence study of {regime} extrapolates"
    study = studies[0]
    youngs = load_spec(study / "study.toml").fixed["particles.youngs_modulus"]
    factor = youngs / similar_youngs_modulus(presets.E_REF, presets.D_REF, presets.preset(regime, "M", 10).d_p)
    status, output = invoke("run", "--regime", regime, "--size", "S", "--fidelity", "5pct", "--out",
                            str(tmp_path / "S"), "--dry-run")  # fmt: skip
    assert status == 0, output
    assert f"h_i/d_p = {_needed(study)}," in output and f"E x {factor:.3g}" in output
    assert f"{study.name}/study.csv" in output and "from the extrapolated" in output
    table = pd.read_csv(study / "convergence.csv").set_index("quantity")
    for quantity in CONVERGED_QUANTITIES:  # each quantity without a limit is named
        if quantity in table.index and table.loc[quantity, "limit"] != table.loc[quantity, "limit"]:
            assert quantity in output


def test_fidelity_falls_back_to_the_accuracy_cost_study_where_no_ladder_member_is_close_enough() -> None:
    """The committed inertial ladder (14-40 d_p) has no member within 0.1% of its extrapolated deposit front (the
    finest is 4% from it), and the viscous regime has no ladder: --fidelity then takes the accuracy-cost choice."""
    from cfdem_collapse.scene.scaling import Regime
    from cfdem_collapse.study.fidelity import choose, choose_converged, choose_for, ladders, results_for

    studies = ladders(Regime.INERTIAL)
    assert studies and all(choose_converged(study, 0.001) is None for study in studies)
    assert choose_for(Regime.INERTIAL, 0.001) == choose(results_for(Regime.INERTIAL), 0.001)
    assert not ladders(Regime.VISCOUS)
    assert choose_for(Regime.VISCOUS, 0.05) == choose(results_for(Regime.VISCOUS), 0.05)


def _needed(study: Path) -> int | None:
    """The largest within_5pct_from of the quantities convergence.csv extrapolates (None: none does)."""
    from cfdem_collapse.study.fidelity import CONVERGED_QUANTITIES

    table = pd.read_csv(study / "convergence.csv").set_index("quantity")
    rows = table.loc[[q for q in CONVERGED_QUANTITIES if q in table.index]]
    rows = rows[rows["limit"].notna()]
    return None if rows.empty or rows["within_5pct_from"].isna().any() else int(rows["within_5pct_from"].max())


@pytest.mark.parametrize(
    ("table", "line", "fragment"),
    [
        ("particles", "d_p = inf", "particles.d_p = inf: must be a finite number"),
        ("particles", "rho_p = nan", "particles.rho_p = nan: must be a finite number"),
        ("fluid", "mu_f = -inf", "fluid.mu_f = -inf: must be a finite number"),
        ("numerics", "end_time = nan", "numerics.end_time = nan: must be a finite number"),
        ("column", "h_i = 0.0", "column.h_i = 0.0: must be > 0"),
        ("fluid", "mu_f = 0.0", "fluid.mu_f = 0.0: must be > 0"),
        ("numerics", "dt = -1e-6", "numerics.dt = -1e-06: must be > 0"),
    ],
)
def test_scene_numbers_must_be_finite_and_in_range(tmp_path: Path, table: str, line: str, fragment: str) -> None:
    scene = tmp_path / "scene.toml"
    scene.write_text(f"[{table}]\n{line}\n" + ("[fluid]\n" if table != "fluid" else ""))
    for verb in ("render", "run"):
        status, output = invoke(verb, "--scene", str(scene), "--out", str(tmp_path / "c"))
        assert status == 2 and fragment in one_error_line(output)
    assert not (tmp_path / "c").exists()


@pytest.mark.parametrize("inside", [False, True])
def test_out_that_is_a_file_or_inside_one_is_refused(tmp_path: Path, inside: bool) -> None:
    blocker = tmp_path / "notes.txt"
    blocker.write_text("a user's notes\n")
    out = blocker / "case" if inside else blocker
    spec = Path(__file__).resolve().parents[1] / "studies/engines.toml"
    for args in (
        ["render", "--regime", "inertial", "--size", "M"],
        ["run", "--regime", "inertial", "--size", "M"],
        ["run", "--regime", "inertial", "--size", "M", "--dry-run"],
        ["study", "run", str(spec)],
        ["study", "run", str(spec), "--dry-run"],
    ):
        status, output = invoke(*args, "--out", str(out))
        assert status == 2, (args, output)
        line = one_error_line(output)
        assert f"--out {out}" in line and ("is inside the file" if inside else "is a file") in line
    assert blocker.read_text() == "a user's notes\n"


def test_a_spec_is_checked_whole_before_anything_is_written(tmp_path: Path) -> None:
    spec = tmp_path / "sweep.toml"
    spec.write_text(
        'name = "sweep"\n[base]\nregime = "inertal"\nsize = "M"\n[set]\nparticles.youngs_modulos = 2.5e6\n'
        '[axes]\nnumerics.seed = [1, "two"]\nparticles.friction = []\n'
    )
    for dry in ([], ["--dry-run"]):
        status, output = invoke("study", "run", str(spec), "--out", str(tmp_path / "study"), *dry)
        assert status == 2
        lines = output.strip().splitlines()
        assert all(line.startswith("error: ") for line in lines) and "Traceback" not in output
        text = "\n".join(lines)
        assert len(lines) == 4, text
        assert "base.regime: unknown preset regime 'inertal'" in text
        assert "did you mean 'particles.youngs_modulus'?" in text
        assert "axes.numerics.seed[1] = 'two': expected int, got str" in text
        assert "axes.particles.friction = []: must be a non-empty list" in text
    assert not (tmp_path / "study").exists()
