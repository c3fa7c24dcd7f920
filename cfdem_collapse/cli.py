"""`collapse`: the command line, a thin layer over the library modules."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from cfdem_collapse.case.render import render_case
from cfdem_collapse.run.runner import RunError, choose_engine, engine_commands, load_case, run_case
from cfdem_collapse.scene import presets, summary
from cfdem_collapse.scene.definition import Fluid, Particles, Scene, SceneError
from cfdem_collapse.study.cli import study_app

app = typer.Typer(add_completion=False, no_args_is_help=True, help=__doc__)
out = Console(width=140)
err = Console(stderr=True, soft_wrap=True)
app.add_typer(study_app, name="study")

Regime_ = Annotated[str | None, typer.Option("--regime", help="free-fall | inertial | viscous")]
Size_ = Annotated[str | None, typer.Option("--size", help="L | M | S (d_p = 5, 1, 0.2 mm)")]
Resolution_ = Annotated[int, typer.Option("--resolution", help=f"h_i / d_p ({presets.PAPER_RESOLUTION} = the paper's)")]
SceneFile_ = Annotated[Path | None, typer.Option("--scene", help="scene TOML file")]


def _fail(error: Exception) -> None:
    err.print(f"[bold red]error:[/] {error}")
    raise typer.Exit(2)


def _scene(regime: str | None, size: str | None, resolution: int, scene_file: Path | None) -> Scene:
    if scene_file is not None:
        return Scene.load(scene_file)
    if regime is None or size is None:
        raise SceneError("give --regime and --size (a preset) or --scene FILE.toml")
    return presets.preset(regime, size, resolution)


_COLUMNS = ("id", "regime", "d_p", "E", "mu_f", "rho_f", "St", "r_rho", "Re", "regime_time")
_HEADERS = ("id", "regime", "d_p (m)", "E (Pa)", "mu_f (Pa s)", "rho_f", "St", "r_rho", "Re", "t_regime (s)")


def _table(rows: list[summary.Summary], title: str) -> Table:
    table = Table(title=title)
    for name in _HEADERS:
        table.add_column(name, justify="left" if name in ("id", "regime") else "right", no_wrap=True)
    for row in rows:
        d = row.as_dict()
        table.add_row(*(f"{d[c]:.4g}" if isinstance(d[c], float) else str(d[c]) for c in _COLUMNS))
    return table


@app.command()
def scale(
    fmt: Annotated[str, typer.Option("--format", help="table | json")] = "table",
    d_p: Annotated[float | None, typer.Option("--d-p", help="particle diameter (m)")] = None,
    mu_f: Annotated[float | None, typer.Option("--mu-f", help="fluid viscosity (Pa s)")] = None,
    rho_f: Annotated[float | None, typer.Option("--rho-f", help="fluid density (kg/m^3)")] = None,
    rho_p: Annotated[float, typer.Option("--rho-p", help="particle density (kg/m^3)")] = Particles.rho_p,
    youngs_modulus: Annotated[float, typer.Option("--E", help="Young's modulus (Pa)")] = presets.E_REF,
    resolution: Resolution_ = presets.PAPER_RESOLUTION,
) -> None:
    """St, r_rho, Re, time scales and regime: Table 1, or a custom scene and its similar scenes."""
    if fmt not in ("table", "json"):
        _fail(SceneError(f"--format = {fmt!r}: choose table or json"))
    try:
        if d_p is None:
            rows, title = summary.table1(resolution), f"J19 Table 1 (h_i = {resolution} d_p)"
        else:
            fluid = Fluid(rho_f, mu_f) if rho_f is not None and mu_f is not None else None
            if (rho_f is None) != (mu_f is None):
                raise SceneError("a custom fluid needs both --rho-f and --mu-f")
            base = presets.preset("inertial", "M", resolution).replace(
                name="custom", particles={"d_p": d_p, "rho_p": rho_p, "youngs_modulus": youngs_modulus}, fluid=fluid
            )
            rows = [summary.summarize(base)] + [summary.summarize(s) for s in summary.similar_scenes(base)]
            title = "custom scene, then its similar scenes (mu_f ~ d^1.5, E ~ d; J19 eqs. 16, 23)"
    except SceneError as error:
        _fail(error)
    if fmt == "json":
        print(json.dumps([r.as_dict() for r in rows], indent=2))
        return
    out.print(_table(rows, title))
    for row in rows:
        out.print(
            f"[bold]{row.id}[/]: {row.physics}; DEM step {row.dt:.3g} s (limit {row.dt_limit:.3g} s: "
            f"{row.dt_limit_reason})"
        )


@app.command()
def render(
    out_dir: Annotated[Path, typer.Option("--out", help="case folder to create")],
    regime: Regime_ = None,
    size: Size_ = None,
    resolution: Resolution_ = presets.DEFAULT_RESOLUTION,
    scene_file: SceneFile_ = None,
) -> None:
    """Render a case folder (scene.toml, DEM/, CFD/ where the scene needs the fluid)."""
    try:
        scene = _scene(regime, size, resolution, scene_file)
        plan = render_case(scene, out_dir)
    except (SceneError, FileExistsError) as error:
        _fail(error)
    out.print(f"rendered {scene.name} into {out_dir}: {plan.reason}")
    for model in plan.models:
        out.print(f"  {model.name}: {model.reason}")


@app.command()
def run(
    case: Annotated[Path | None, typer.Argument(help="rendered case folder")] = None,
    regime: Regime_ = None,
    size: Size_ = None,
    resolution: Resolution_ = presets.DEFAULT_RESOLUTION,
    scene_file: SceneFile_ = None,
    out_dir: Annotated[Path | None, typer.Option("--out", help="case folder (default: runs/<ID>-r<N>)")] = None,
    engine: Annotated[str, typer.Option("--engine", help="auto | liggghts | cfdem | builtin")] = "auto",
    n_procs: Annotated[
        int | None, typer.Option("--np", help="MPI processes (DEM-only runs; CFD-DEM cases use their scene's)")
    ] = None,
    resume: Annotated[bool, typer.Option("--resume", help="continue an interrupted run")] = False,
    force: Annotated[bool, typer.Option("--force", help="run again; old results move to archive/")] = False,
    dry_run: Annotated[bool, typer.Option("--dry-run", help="print the command sequence only")] = False,
) -> None:
    """Run a case folder, or render a preset first and run it."""
    try:
        if case is None:
            scene = _scene(regime, size, resolution, scene_file)
            case = out_dir or Path("runs") / f"{scene.name}-r{resolution}"
            if not (case / "scene.toml").exists():
                render_case(scene, case)
        if dry_run:
            scene = load_case(case)
            chosen = choose_engine(scene, engine)
            typer.echo(f"engine: {chosen}")
            for command in engine_commands(case, scene, chosen, n_procs, resume, dry_run=True):
                typer.echo(command.shell())
            return
        manifest = run_case(case, engine, n_procs, resume, force, err)
    except (SceneError, FileExistsError, RunError) as error:
        _fail(error)
    out.print(f"{case}: finished in {manifest.data['wall_time']:.1f} s; analyse with `collapse analyze {case}`")


@app.command()
def analyze(case: Annotated[Path, typer.Argument(help="case folder with a finished run")]) -> None:
    """post/series.csv (t, x_f, y_t, Ekx_p, Eky_p, E0) and figures/*.png from a run's dumps."""
    from cfdem_collapse.analysis.report import (
        analyze_case,
    )  # pandas, matplotlib, foamlib: 0.7 s of imports the other verbs skip

    try:
        series_path, figures = analyze_case(case)
    except (FileNotFoundError, ValueError) as error:
        _fail(error)
    out.print(f"wrote {series_path}")
    for path in figures:
        out.print(f"wrote {path}")


if __name__ == "__main__":
    app()
