"""`collapse`: the command line, a thin layer over the library modules.

Every expected failure is a CollapseError (cfdem_collapse.errors); the
command group catches it, and click's usage errors (an option out of range, a
choice not in its Enum), in one place and prints one line `error: ...` with
exit status 2, no traceback. A command that is refused writes nothing.
"""

from __future__ import annotations

import json
import signal
import threading
from enum import StrEnum
from pathlib import Path
from types import FrameType
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table
from typer.core import TyperGroup

from cfdem_collapse import __version__
from cfdem_collapse.case.render import case_files, render_case
from cfdem_collapse.errors import CollapseError, RunError, SceneError
from cfdem_collapse.run.engines import Engine, RunOptions, choose_engine, engine_commands
from cfdem_collapse.run.runner import load_case, run_case
from cfdem_collapse.scene import presets, summary
from cfdem_collapse.scene.definition import Fluid, Particles, Scene
from cfdem_collapse.scene.presets import Size
from cfdem_collapse.scene.scaling import Regime
from cfdem_collapse.study.cli import study_app

__all__ = [
    "CollapseGroup",
    "Fidelity_",
    "OutputFormat",
    "Regime_",
    "Resolution_",
    "SceneFile_",
    "Size_",
    "analyze",
    "app",
    "err",
    "fail",
    "main",
    "out",
    "render",
    "run",
    "scale",
]

out = Console(width=140)
err = Console(stderr=True, soft_wrap=True)


def fail(message: str, detail: str = "") -> None:
    """The one way a command ends in error: `error: message` (one such line per line of the message, e.g. each
    problem of a study spec; + the failed solver's last log lines), status 2."""
    for line in message.splitlines() or [message]:
        err.print(f"[bold red]error:[/] {escape(line)}")
    if detail:
        err.print(escape(detail.rstrip("\n")), style="dim", highlight=False)
    raise typer.Exit(2)


class CollapseGroup(TyperGroup):
    """The command group: CollapseError and bad option values of any command become `error: ...`, status 2.

    Bad values (out of range, not one of an Enum's choices, a missing option)
    are typer's BadParameter; other usage errors keep typer's own display.
    """

    def invoke(self, ctx: Any) -> Any:
        try:
            return super().invoke(ctx)
        except CollapseError as error:
            fail(str(error), error.tail if isinstance(error, RunError) else "")
        except typer.BadParameter as error:
            fail(error.format_message())


app = typer.Typer(add_completion=False, no_args_is_help=True, cls=CollapseGroup)
app.add_typer(study_app, name="study")


class OutputFormat(StrEnum):
    """`collapse scale --format`: a table or a JSON list."""

    TABLE = "table"
    JSON = "json"


def _print_version(value: bool) -> None:
    if value:
        typer.echo(f"cfdem_collapse {__version__}")
        raise typer.Exit()


def _interrupt(signum: int, _frame: FrameType | None) -> None:
    raise KeyboardInterrupt(signal.Signals(signum).name)


def _stop_on_signals() -> None:
    """SIGINT, SIGTERM and SIGHUP stop a command as Ctrl-C does (a run stops its solver's process group and records
    itself interrupted; a study stops its members), also when the shell that started `collapse` in the background
    left SIGINT ignored, as a non-interactive shell does for `collapse ... &`."""
    if threading.current_thread() is not threading.main_thread():
        return  # only the main thread may set handlers (a command invoked from another thread keeps them)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    for stop in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(stop, _interrupt)


@app.callback()
def main(
    version: Annotated[
        bool, typer.Option("--version", callback=_print_version, is_eager=True, help="print the version and exit")
    ] = False,
) -> None:
    """Immersed granular column collapses (Jing et al. 2019) with LIGGGHTS, OpenFOAM and CFDEMcoupling."""
    _stop_on_signals()


Regime_ = Annotated[Regime | None, typer.Option("--regime", help="flow regime of the preset (J19 Table 1)")]
Size_ = Annotated[Size | None, typer.Option("--size", help="L | M | S (d_p = 5, 1, 0.2 mm)")]
Resolution_ = Annotated[
    int,
    typer.Option(
        "--resolution", min=presets.MIN_RESOLUTION, help=f"h_i / d_p ({presets.PAPER_RESOLUTION} = the paper's)"
    ),
]
SceneFile_ = Annotated[Path | None, typer.Option("--scene", help="scene TOML file")]
Fidelity_ = Annotated[
    str | None,
    typer.Option(
        "--fidelity",
        help="e.g. 5pct: the coarsest resolution within 5% of the regime's extrapolated runout where a committed "
        "convergence study has one (studies/results/convergence_*), else the cheapest settings within 5% of the "
        "reference of its accuracy-cost study (studies/results/accuracy_cost_<regime>/); the choice is printed",
    ),
]


def _scene(regime: Regime | None, size: Size | None, resolution: int, scene_file: Path | None) -> Scene:
    if scene_file is not None:
        return Scene.load(scene_file)
    if regime is None or size is None:
        raise SceneError("give --regime and --size (a preset) or --scene FILE.toml")
    return presets.preset(regime, size, resolution)


def _fidelity_scene(
    regime: Regime | None,
    size: Size | None,
    resolution: int | None,
    level: str,
    case: Path | None,
    scene_file: Path | None,
) -> Scene:
    """The preset at the settings the committed accuracy-cost study chose; prints where they come from."""
    from cfdem_collapse.study import fidelity  # pandas only here

    if case is not None or scene_file is not None or resolution is not None:
        raise SceneError("--fidelity chooses a preset's resolution and numerics: give --regime and --size only "
                         "(not a case folder, --scene or --resolution)")  # fmt: skip
    if regime is None or size is None:
        raise SceneError("--fidelity needs --regime and --size")
    choice = fidelity.choose_for(regime, fidelity.parse_level(level))
    err.print(choice.describe())
    return fidelity.fidelity_scene(regime, size, choice)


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
    fmt: Annotated[OutputFormat, typer.Option("--format", help="table or JSON list")] = OutputFormat.TABLE,
    d_p: Annotated[float | None, typer.Option("--d-p", help="particle diameter (m)")] = None,
    mu_f: Annotated[float | None, typer.Option("--mu-f", help="fluid viscosity (Pa s)")] = None,
    rho_f: Annotated[float | None, typer.Option("--rho-f", help="fluid density (kg/m^3)")] = None,
    rho_p: Annotated[float, typer.Option("--rho-p", help="particle density (kg/m^3)")] = Particles.rho_p,
    youngs_modulus: Annotated[float, typer.Option("--E", help="Young's modulus (Pa)")] = presets.E_REF,
    resolution: Resolution_ = presets.PAPER_RESOLUTION,
    plot: Annotated[Path | None, typer.Option("--plot", help="draw J19 Fig. 1 with these scenes into FILE")] = None,
) -> None:
    """St, r_rho, Re, time scales and regime: Table 1, or a custom scene and its similar scenes."""
    scenes: list[Scene] = []
    if d_p is None:
        rows, title = summary.table1(resolution), f"J19 Table 1 (h_i = {resolution} d_p)"
    else:
        if (rho_f is None) != (mu_f is None):
            raise SceneError("a custom fluid needs both --rho-f and --mu-f")
        fluid = Fluid(rho_f, mu_f) if rho_f is not None and mu_f is not None else None
        base = presets.preset(Regime.INERTIAL, Size.M, resolution).replace(
            name="custom", particles={"d_p": d_p, "rho_p": rho_p, "youngs_modulus": youngs_modulus}, fluid=fluid
        )
        scenes = [base, *summary.similar_scenes(base)]
        rows = [summary.summarize(s) for s in scenes]
        title = "custom scene, then its similar scenes (mu_f ~ d^1.5, E ~ d; J19 eqs. 16, 23)"
    if plot is not None:
        from cfdem_collapse.analysis import phase_diagram  # matplotlib: imported only for a plot

        (err if fmt is OutputFormat.JSON else out).print(f"wrote {phase_diagram.draw(plot, scenes)}")
    if fmt is OutputFormat.JSON:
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
    scene = _scene(regime, size, resolution, scene_file)
    plan = render_case(scene, out_dir)
    out.print(f"rendered {scene.name} into {out_dir}: {plan.reason}")
    for model in plan.models:
        out.print(f"  {model.name}: {model.reason}")


@app.command()
def run(
    case: Annotated[Path | None, typer.Argument(help="rendered case folder")] = None,
    regime: Regime_ = None,
    size: Size_ = None,
    resolution: Annotated[
        int | None,
        typer.Option(
            "--resolution",
            min=presets.MIN_RESOLUTION,
            help=f"h_i / d_p [default: {presets.DEFAULT_RESOLUTION}; {presets.PAPER_RESOLUTION} = the paper's]",
        ),
    ] = None,
    scene_file: SceneFile_ = None,
    fidelity: Fidelity_ = None,
    out_dir: Annotated[Path | None, typer.Option("--out", help="case folder (default: runs/<ID>-r<N>)")] = None,
    engine: Annotated[Engine, typer.Option("--engine", help="auto: liggghts if dry, else cfdem or builtin")] = (
        Engine.AUTO
    ),
    n_procs: Annotated[
        int | None,
        typer.Option("--np", min=1, help="MPI ranks (liggghts, builtin; cfdem runs the scene's numerics.n_procs)"),
    ] = None,
    resume: Annotated[bool, typer.Option("--resume", help="continue an interrupted run")] = False,
    force: Annotated[bool, typer.Option("--force", help="run again; old results move to archive/")] = False,
    dry_run: Annotated[bool, typer.Option("--dry-run", help="print the command sequence only; writes nothing")] = False,
) -> None:
    """Run a case folder, or render a preset first and run it."""
    if fidelity is not None or case is None:
        if fidelity is not None:
            scene = _fidelity_scene(
                regime, size, resolution=resolution, level=fidelity, case=case, scene_file=scene_file
            )
            default = Path("runs") / f"{scene.name}-{fidelity}"
        else:
            resolution = resolution or presets.DEFAULT_RESOLUTION
            scene = _scene(regime, size, resolution, scene_file)
            default = Path("runs") / f"{scene.name}-r{resolution}"
        case = out_dir or default
        rendered = (case / "scene.toml").exists()
        if not rendered:
            case_files(scene, case)  # renders in memory: refuses (CfdCaseError, ...) before anything is written
    else:
        scene, rendered = load_case(case), True
    options = RunOptions(engine=choose_engine(scene, engine), n_procs=n_procs, resume=resume, force=force)
    if dry_run:
        typer.echo(f"engine: {options.engine}")
        for command in engine_commands(case, scene, options, dry_run=True):
            typer.echo(command.shell())
        return
    if not rendered:
        engine_commands(case, scene, options)  # a refused run of a preset renders nothing
        render_case(scene, case)
    manifest = run_case(case, options, console=err)
    out.print(f"{case}: finished in {manifest.data['wall_time']:.1f} s; analyse with `collapse analyze {case}`")


@app.command()
def analyze(case: Annotated[Path, typer.Argument(help="case folder with a finished run")]) -> None:
    """post/series.csv (t, x_f, y_t, Ekx_p, Eky_p, E0) and figures/*.png from a run's dumps.

    A run that was killed, or is still going, may have left its last dump or CFD time half written:
    the analysis reads every complete frame before it and says what it skipped."""
    # pandas, matplotlib, foamlib: 0.7 s of imports the other verbs skip
    from cfdem_collapse.analysis.report import analyze_case
    from cfdem_collapse.run.lock import live_holder

    holder = live_holder(case)
    if holder is not None:
        out.print(f"note: a run of {case} is going (pid {holder['pid']}): analysing the frames written so far")
    series_path, figures = analyze_case(case, notify=lambda message: out.print(f"note: {message}"))
    out.print(f"wrote {series_path}")
    for path in figures:
        out.print(f"wrote {path}")


if __name__ == "__main__":
    app()
