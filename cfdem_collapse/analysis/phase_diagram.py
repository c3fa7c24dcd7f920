"""The (St, r_rho) phase diagram of J19 Fig. 1, with Table 1's nine cases and any scenes marked.

Regions are shaded by :func:`cfdem_collapse.scene.scaling.classify` itself
(evaluated on a log grid), so the picture cannot disagree with the regime a
scene is given elsewhere. Two boundary sets are drawn, as in J19 Fig. 1:

- solid: Courrech du Pont et al. (2003), St = 10, r_rho = 4, Re = St / r_rho = 2.5;
- dotted: Cassar et al. (2005), the conceptual St = 1, r_rho = 1, Re = 1.

Markers follow J19 Fig. 1: circles for the free-fall cases (FL, FM, FS),
triangles for the inertial ones, squares for the viscous ones; each is
filled with the colour of the regime it falls in. Scenes (a case, or a
study's members) are stars labelled with their names. Dry scenes are placed
with the properties of air, as J19 does for its free-fall cases (section 3.2).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cfdem_collapse.errors import OutputExistsError
from cfdem_collapse.files import save_figure
from cfdem_collapse.scene import summary
from cfdem_collapse.scene.definition import Scene
from cfdem_collapse.scene.scaling import CASSAR, COURRECH_DU_PONT, Regime, RegimeBoundaries, classify

__all__ = [
    "GRID",
    "MARKER_COLOUR",
    "REGIME_COLOUR",
    "R_RHO_RANGE",
    "SCENE_SHAPE",
    "ST_RANGE",
    "TABLE1_SHAPE",
    "Marker",
    "axis_ranges",
    "boundary_segments",
    "draw",
    "regime_map",
    "scene_markers",
    "shading",
    "table1_markers",
]

#: Fill colour of each regime (light, so that the markers stand out).
REGIME_COLOUR = {Regime.FREE_FALL: "#9ecae1", Regime.INERTIAL: "#a1d99b", Regime.VISCOUS: "#fdae6b"}
#: Marker colour of each regime (the same hue, saturated).
MARKER_COLOUR = {Regime.FREE_FALL: "#2171b5", Regime.INERTIAL: "#238b45", Regime.VISCOUS: "#d94801"}
#: Marker shape of the Table 1 cases by their letter (J19 Fig. 1).
TABLE1_SHAPE = {"F": "o", "I": "^", "V": "s"}
SCENE_SHAPE = "*"
#: Axis range at least covering J19 Fig. 1's (widened to fit every marker).
ST_RANGE = (1e-3, 1e5)
R_RHO_RANGE = (0.5, 100.0)
#: Shading grid points per axis.
GRID = 400


@dataclass(frozen=True)
class Marker:
    """A point of the diagram: label, (St, r_rho) (J19 eqs. 13-14), the regime it lies in, and how it is drawn."""

    label: str
    st: float
    r_rho: float
    regime: Regime
    shape: str

    @property
    def colour(self) -> str:
        return MARKER_COLOUR[self.regime]


def _marker(row: summary.Summary, shape: str) -> Marker:
    return Marker(row.id, row.St, r_rho=row.r_rho, regime=classify(row.St, row.r_rho), shape=shape)


def table1_markers() -> list[Marker]:
    """The nine cases of J19 Table 1 (St and r_rho do not depend on the column's resolution)."""
    return [_marker(row, TABLE1_SHAPE[row.id[0]]) for row in summary.table1()]


def scene_markers(scenes: Sequence[Scene]) -> list[Marker]:
    """One star per scene (dry scenes with air's properties, as J19's free-fall cases)."""
    return [_marker(summary.summarize(scene), SCENE_SHAPE) for scene in scenes]


def regime_map(st: np.ndarray, r_rho: np.ndarray, boundaries: RegimeBoundaries = COURRECH_DU_PONT) -> np.ndarray:
    """Regime index (position in list(Regime)) of every (St, r_rho) pair of two broadcastable arrays."""
    order = list(Regime)
    classify_one = np.vectorize(lambda s, r: order.index(classify(float(s), float(r), boundaries)))
    return np.asarray(classify_one(st, r_rho), dtype=int)


def boundary_segments(
    b: RegimeBoundaries, st_range: tuple[float, float], r_range: tuple[float, float]
) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """The three boundary lines of a set as ((St0, St1), (r0, r1)) segments, meeting at (b.st, b.r_rho).

    St = b.st above r_rho = b.r_rho, r_rho = b.r_rho right of St = b.st, and
    Re = b.re, i.e. r_rho = St / b.re, left of St = b.st (both published sets
    have b.re = b.st / b.r_rho, so the three meet in one point).
    """
    return [
        ((b.st, b.st), (b.r_rho, r_range[1])),
        ((b.st, st_range[1]), (b.r_rho, b.r_rho)),
        ((st_range[0], b.st), (st_range[0] / b.re, b.st / b.re)),
    ]


def shading(st_range: tuple[float, float], r_range: tuple[float, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The shaded image: GRID log-spaced St and r_rho values and the regime index at each (r_rho row, St column)."""
    st, r = np.geomspace(*st_range, GRID), np.geomspace(*r_range, GRID)
    return st, r, regime_map(st[None, :], r[:, None])


def axis_ranges(markers: Sequence[Marker]) -> tuple[tuple[float, float], tuple[float, float]]:
    """(St, r_rho) axis limits: ST_RANGE x R_RHO_RANGE, widened to hold every marker."""
    st = [m.st for m in markers]
    r = [m.r_rho for m in markers]
    return (
        (min(ST_RANGE[0], min(st) / 3), max(ST_RANGE[1], max(st) * 3)),
        (min(R_RHO_RANGE[0], min(r) / 1.5), max(R_RHO_RANGE[1], max(r) * 1.5)),
    )


def _coincident(markers: Sequence[Marker]) -> dict[tuple[float, float], list[str]]:
    """Labels of markers drawn at the same place (IL, IM, IS share one point), keyed by the first one's position."""
    groups: dict[tuple[float, float], list[str]] = {}
    for m in markers:
        key = next((k for k in groups if np.allclose(k, (m.st, m.r_rho), rtol=1e-3)), (m.st, m.r_rho))
        groups.setdefault(key, []).append(m.label)
    return groups


def draw(path: Path, scenes: Sequence[Scene] = (), replace: bool = False) -> Path:
    """Draw J19 Fig. 1 into `path` (PNG, PDF, SVG by suffix) with the Table 1 cases and `scenes` marked.

    An existing file is an error unless `replace` (a case's figures/ are
    regenerated by each analysis; a file a user named is not overwritten).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap
    from matplotlib.lines import Line2D

    path = Path(path)
    if path.exists() and not replace:
        raise OutputExistsError(f"{path} exists: choose another file name or remove it", path=path)
    table, marked = table1_markers(), scene_markers(scenes)
    st_range, r_range = axis_ranges(table + marked)
    st, r, shade = shading(st_range, r_range)
    regimes = list(Regime)

    fig, ax = plt.subplots(figsize=(6.4, 5.0), constrained_layout=True)
    ax.pcolormesh(
        st,
        r,
        shade,
        cmap=ListedColormap([REGIME_COLOUR[g] for g in regimes]),
        vmin=-0.5,
        vmax=len(regimes) - 0.5,
        shading="nearest",
        rasterized=True,
    )
    for boundaries, style in ((COURRECH_DU_PONT, "-"), (CASSAR, ":")):
        for xs, ys in boundary_segments(boundaries, st_range, r_range):
            ax.plot(xs, ys, style, color="k", lw=1.3)
    for markers, size, offset, weight in ((table, 8, (5, 6), "normal"), (marked, 14, (7, -13), "bold")):
        for m in markers:
            ax.plot(m.st, m.r_rho, m.shape, ms=size, mfc=m.colour, mec="k", zorder=3)
        for position, labels in _coincident(markers).items():
            text = ", ".join(labels)
            ax.annotate(text, position, xytext=offset, textcoords="offset points", fontsize=7, weight=weight)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlim(st_range)
    ax.set_ylim(r_range)
    ax.set_xlabel("Stokes number St (J19 eq. 13)")
    ax.set_ylabel(r"density ratio $r_\rho$ (J19 eq. 14)")
    b = COURRECH_DU_PONT
    for regime, (x, y) in {
        Regime.FREE_FALL: (b.st * 30, b.r_rho * 6),
        Regime.INERTIAL: (b.st * 300, b.r_rho / 5),
        Regime.VISCOUS: (b.st / 1e3, b.r_rho * 6),
    }.items():
        ax.text(x, y, regime.value, ha="center", fontsize=11, style="italic", color=MARKER_COLOUR[regime])
    handles = [
        Line2D([], [], ls="-", color="k", label="Courrech du Pont et al. (2003): St = 10, $r_\\rho$ = 4, Re = 2.5"),
        Line2D([], [], ls=":", color="k", label="Cassar et al. (2005): St = 1, $r_\\rho$ = 1, Re = 1"),
    ]
    fig.legend(handles=handles, loc="outside lower center", fontsize=7, frameon=False)
    ax.set_title("Flow regimes (J19 Fig. 1), shaded by Courrech du Pont's boundaries", fontsize=9)
    save_figure(fig, path)
    plt.close(fig)
    return path
