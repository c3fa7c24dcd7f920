"""Study specs and members without running anything: axes, ids, overrides, and clear errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from cfdem_collapse.errors import StudyError
from cfdem_collapse.scene import presets
from cfdem_collapse.scene.definition import SceneError
from cfdem_collapse.study.members import apply_overrides, expand
from cfdem_collapse.study.metrics import arrest_time, travel_time
from cfdem_collapse.study.spec import find_spec, load_spec, parse_spec, shipped_specs

ORIGIN = Path("/nowhere/spec.toml")


def spec(body: str):
    return parse_spec('name = "t"\n' + body, ORIGIN)


def test_axes_product_ids_and_values() -> None:
    members = expand(
        spec(
            '[base]\nregime = "inertial"\nsize = "M"\n'
            "[set]\nnumerics.end_time = 0.1\n"
            "[axes]\nresolution = [8, 14]\nparticles.youngs_modulus = [2.5e8, 1e7]\nnumerics.seed = [2]\n"
        )
    )
    assert [m.id for m in members] == ["IM-r8-E2.5e8-s2", "IM-r8-E1e7-s2", "IM-r14-E2.5e8-s2", "IM-r14-E1e7-s2"]
    m = members[3]
    assert m.scene is not None and m.scene.name == m.id
    assert m.scene.column.h_i == 14 and m.scene.particles.youngs_modulus == 1e7 and m.scene.numerics.seed == 2
    assert m.scene.numerics.end_time == 0.1  # [set] reaches every member
    assert m.scene.fluid == presets.preset("inertial", "M", 14).fluid  # the rest is the preset's


def test_regime_axis_changes_the_preset() -> None:
    members = expand(spec('[base]\nsize = "S"\nresolution = 6\n[axes]\nregime = ["free-fall", "viscous"]\n'))
    assert [m.id for m in members] == ["FS-r6", "VS-r6"]
    assert members[0].scene.fluid is None and members[1].scene.fluid is not None


def test_invalid_member_keeps_its_error() -> None:
    members = expand(
        spec('[base]\nregime = "free-fall"\nsize = "M"\nresolution = 6\n[axes]\ncolumn.h_i = [6.0, 50.0]\n')
    )
    assert members[0].scene is not None
    assert members[1].scene is None and "column.h_i = 50.0" in members[1].error and "domain.H" in members[1].error


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"particles.stiffness": 1.0}, "[particles] has no field 'stiffness'"),
        ({"youngs_modulus": 1.0}, "not a scene field"),
        ({"particles.youngs_modulus": -1.0}, "particles.youngs_modulus = -1.0: must be > 0"),
    ],
)
def test_override_errors_name_the_field(overrides: dict, message: str) -> None:
    with pytest.raises(SceneError) as error:
        apply_overrides(presets.preset("free-fall", "M", 6), overrides)
    assert message in str(error.value)


def test_fluid_field_on_a_dry_base_adds_the_fluid() -> None:
    scene = apply_overrides(presets.preset("free-fall", "M", 6), {"fluid.mu_f": 2e-3})
    assert scene.fluid is not None and scene.fluid.mu_f == 2e-3


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("[axes]\nnumerics.seed = [1]\n", "[base] missing"),
        ('[base]\nregime = "free-fall"\nsize = "M"\n', "no members"),
        ('[base]\nregime = "free-fall"\nsize = "M"\n[axes]\nnumerics.seed = 3\n', "axes.numerics.seed = 3"),
        ('[base]\nregime = "free-fall"\nsize = "M"\n[axes]\nnumerics.seed = [1, 1]\n', "values repeat"),
        ('[base]\nregime = "free-fall"\nsize = "M"\nmesh = 1\n[axes]\nnumerics.seed = [1]\n', "['mesh'] in [base]"),
        ('[base]\nscene = "absent.toml"\n[axes]\nnumerics.seed = [1]\n', "base.scene = 'absent.toml': no such file"),
        ('colour = 1\n[base]\nregime = "free-fall"\nsize = "M"\n', "unknown key(s) ['colour']"),
        (
            '[base]\nregime = "inertial"\nsize = "M"\n[axes]\nengine = ["cfdem", "fast"]\n',
            "axes.engine[1] = 'fast': choose",
        ),
        ('[base]\nregime = "inertial"\nsize = "M"\n[set]\nengine = "cfdem"\n[axes]\nresolution = [6]\n', "set.engine"),
    ],
)
def test_spec_errors_name_the_key(body: str, message: str) -> None:
    with pytest.raises(StudyError) as error:
        spec(body)
    assert message in str(error.value)


def test_engine_axis_names_the_members_and_runs_each_on_its_engine(tmp_path: Path) -> None:
    from cfdem_collapse.study.folder import MemberState, State, member_commands

    body = '[base]\nregime = "inertial"\nsize = "M"\nresolution = 6\n[axes]\nengine = ["builtin", "cfdem"]\n'
    members = expand(spec(body))
    assert [m.id for m in members] == ["IM-r6-builtin", "IM-r6-cfdem"]
    assert members[0].scene == members[1].scene.replace(name=members[0].id)  # the same scene: only the engine differs
    for member in members:
        (run, _analyze) = member_commands(tmp_path, MemberState(member, State.PENDING), "auto", force=False)
        assert run[run.index("--engine") + 1] == member.values["engine"]


def test_a_member_with_its_own_engine_reuses_only_a_run_of_that_engine() -> None:
    from cfdem_collapse.study.reuse import _same_run

    body = '[base]\nregime = "inertial"\nsize = "M"\nresolution = 6\n[axes]\nengine = ["builtin", "cfdem"]\n'
    builtin, cfdem = expand(spec(body))
    run = {"scene": builtin.scene.to_dict(), "engine": "builtin", "n_steps": builtin.scene.n_steps,
           "dt": builtin.scene.dt, "end_time": builtin.scene.end_time}  # fmt: skip
    assert _same_run(run, builtin) and not _same_run(run, cfdem)  # the same scene, but not the same engine


def test_a_study_continues_only_a_shipped_one() -> None:
    body = '[base]\nregime = "free-fall"\nsize = "M"\n[axes]\nresolution = [40]\n'
    assert spec('continues = "accuracy_cost_free-fall"\n' + body).continues == "accuracy_cost_free-fall"
    with pytest.raises(StudyError, match="continues = 'accuracy_cost_dry': name a shipped study"):
        spec('continues = "accuracy_cost_dry"\n' + body)


def test_unknown_reference_and_duplicate_ids() -> None:
    with pytest.raises(StudyError, match="reference = 'FM-r9': no such member"):
        expand(spec('reference = "FM-r9"\n[base]\nregime = "free-fall"\nsize = "M"\n[axes]\nresolution = [6]\n'))
    with pytest.raises(StudyError, match="same id"):
        expand(
            spec('[base]\nregime = "free-fall"\nsize = "M"\n[[members]]\nresolution = 6\n[[members]]\nresolution = 6\n')
        )


def test_shipped_specs_parse_and_expand() -> None:
    specs = shipped_specs()
    assert {"accuracy_cost_free-fall", "accuracy_cost_inertial"} <= set(specs)
    for path in specs.values():
        members = expand(load_spec(path))
        assert members and all(m.scene is not None for m in members)
    assert find_spec("accuracy_cost_inertial") == specs["accuracy_cost_inertial"]
    with pytest.raises(StudyError, match="collapse study list"):
        find_spec("no-such-study")


def test_arrest_time_is_the_fronts_last_step() -> None:
    import numpy as np

    t = np.linspace(0, 5, 11)
    runout = np.array([0, 0.2, 0.6, 1.0, 1.3, 1.45, 1.5, 1.502, 1.502, 1.503, 1.503])
    energy = np.array([0, 0.05, 0.1, 0.08, 0.05, 0.02, 0.01, 0.004, 0.002, 0.001, 0.001])
    assert arrest_time(t, runout, energy) == t[6]  # within 1% of l_i from t = 3 on
    assert np.isnan(arrest_time(t, runout, np.full(11, 0.01)))  # still moving at the end: unknown
    late = runout.copy()
    late[-1] = 1.52  # one grain creeps forward at the very end: the arrest moves to it, t_95 hardly
    assert arrest_time(t, late, energy) == t[-1]
    assert travel_time(t, runout) == travel_time(t, late) == t[5]  # 1.45 >= 0.95 x 1.503 (and x 1.52)
    assert np.isnan(travel_time(t, np.zeros(11)))  # a front that never moved


BASE = '[base]\nregime = "free-fall"\nsize = "M"\nresolution = 6\n'


def test_a_study_folder_refuses_another_spec(tmp_path: Path) -> None:
    from cfdem_collapse.study.folder import prepare

    first = spec(BASE + "[axes]\nnumerics.seed = [1, 2]\n")
    prepare(first, tmp_path / "s", expand(first))
    assert (tmp_path / "s/members/FM-r6-s2/scene.toml").exists()
    prepare(first, tmp_path / "s", expand(first))  # the same spec again: fine (idempotent)
    other = spec(BASE + "[axes]\nnumerics.seed = [1, 3]\n")
    with pytest.raises(StudyError, match="holds a different study"):
        prepare(other, tmp_path / "s", expand(other))


@pytest.mark.solver
def test_dry_run_prints_each_members_commands_and_writes_nothing(tmp_path: Path) -> None:
    import subprocess
    import sys

    spec_file = tmp_path / "s.toml"
    spec_file.write_text('name = "t"\n' + BASE + "[axes]\nnumerics.seed = [1, 2]\n")
    collapse = str(Path(sys.executable).with_name("collapse"))
    result = subprocess.run(
        [collapse, "study", "run", str(spec_file), "--out", str(tmp_path / "out"), "--dry-run"],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, result.stderr
    assert (
        "FM-r6-s1: " in result.stderr
        and f"run {tmp_path / 'out/members/FM-r6-s2'} --engine auto --np 1" in result.stderr
    )
    assert not (tmp_path / "out").exists()
