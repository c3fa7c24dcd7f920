"""Rondon, Pouliquen & Aussillous (2011), Phys. Fluids 23, 073301: a dense and a loose column of glass beads
collapsing in a viscous liquid, as scenes at an affordable resolution.

The experiment: beads of d = 225 um and rho_s = 2500 kg/m^3 in a water-Ucon mixture of rho_f = 1010 kg/m^3 and
nu = 1.2e-5 m^2/s, a column of L_i = 6 cm behind a gate, H = 4.2 cm at phi ~ 0.60 (dense) and 4.8 cm at
phi ~ 0.55 (loose) (the parameters as modelled in SedFoam's tutorials/laminar/2DCollapse and Rauter 2021). At
1:1 the column holds ~270 x 190 beads in its plane, ~0.5 M in a 10-bead slice. Its St = 0.066 and
r_rho = 1.57 put it in the viscous regime (J19 Fig. 1).

The scenes keep the column's size in metres and scale the grains up to h_i / d_p = `resolution` (for the dense
column; the loose one is 8/7 as tall) by J19's similarity rules: the viscosity as d_p^1.5 (eq. 16), which keeps
St (eq. 13) and r_rho (eq. 14), and the Young's modulus as d_p (eq. 23, from J19's 2.5e8 Pa at 1 mm), times
`STIFFNESS_FACTOR` to afford the run (J19 Appendix D and the stiffness study: the deposit barely moves with E).
The grain-scale times of the viscous regime, t_V and the pore pressure's Darcy time alike, scale as
mu h / d_p^2, so the simulation's times compare with the experiment's in units of t_V (`lab_time`), and its
pressures in Pa directly (the column and the densities are the experiment's). The periodic width is
J19's 10 d_p, the box 4.5 L_i long (the loose runout reaches 3.5 L_i) and twice the loose column high over the base
(the pour fills that).

No one viscosity keeps every time of the experiment at a coarse resolution. A liquefied column flows as a
viscous gravity current of a dense suspension, in a time ~ mu_eff L_i / (Delta rho phi g H^2) with mu_eff
proportional to mu: the similar viscosity stretches that time by (d_p / 225 um)^1.5 in seconds (x44 at 15 d_p)
and by (d_p / 225 um)^2 in units of t_V (x155). The `Viscosity.EXPERIMENT` scenes keep the experiment's liquid
instead, so that this time is the experiment's in seconds (and times compare in seconds), at the cost of St
(x(d_p / 225 um)^1.5: 2.9 at 15 d_p, St / r_rho = 1.85 against the inertial regime's 2.5 on J19 Fig. 1) and of
the Darcy time (x(225 um / d_p)^2 in seconds, 1/155 at 15 d_p).
"""

from __future__ import annotations

import math
from enum import StrEnum

from cfdem_collapse.scene import scaling
from cfdem_collapse.scene.definition import Column, Domain, Fluid, Numerics, Particles, Scene
from cfdem_collapse.scene.presets import D_REF, E_REF

__all__ = [
    "D_LAB", "FRAMES", "HEIGHT", "LENGTH", "LAB_TIME_SPAN", "LIQUID_FRAMES", "LIQUID_TIME_SPAN", "MU_LAB", "Packing",
    "RHO_F", "RHO_P", "SOLID_FRACTION", "STIFFNESS_FACTOR", "Viscosity", "lab_time", "lab_viscous_time", "scene",
]  # fmt: skip


class Packing(StrEnum):
    """The experiment's two initial packings."""

    DENSE = "dense"
    LOOSE = "loose"


class Viscosity(StrEnum):
    """How a scene with grains larger than the experiment's chooses its liquid's viscosity (module docstring)."""

    SIMILAR = "similar"  #: J19 eq. 16, mu ~ d_p^1.5: St and r_rho kept; times compare in units of t_V
    EXPERIMENT = "experiment"  #: the experiment's liquid: the liquefied column's flow time kept; times in seconds


D_LAB = 225e-6  #: bead diameter [m]
RHO_P, RHO_F = 2500.0, 1010.0  #: bead and liquid densities [kg/m^3]
MU_LAB = 1.2e-5 * RHO_F  #: the liquid's dynamic viscosity [Pa s] (nu = 1.2e-5 m^2/s)
LENGTH = 0.06  #: the column's length behind the gate [m]
HEIGHT = {Packing.DENSE: 0.042, Packing.LOOSE: 0.048}  #: its height [m]
SOLID_FRACTION = {Packing.DENSE: 0.60, Packing.LOOSE: 0.55}  #: its initial solid fraction
#: The scenes' E over J19's similar E (E_REF d_p / D_REF): 100x softer grains, a 10x longer DEM step.
STIFFNESS_FACTOR = 0.01
#: Simulated span in the experiment's seconds: the loose front stops by ~4 s; the dense one creeps for tens of
#: seconds (its surface profiles reach 11.6 cm at 18 s and 12.0 cm at 60 s) and its base pressure is back within a
#: few Pa of 0 by ~30 s.
LAB_TIME_SPAN = {Packing.DENSE: 40.0, Packing.LOOSE: 12.0}
#: Frames (and CFD write times) over that span: every 0.25 s (dense) and 0.15 s (loose) of the experiment.
FRAMES = {Packing.DENSE: 160, Packing.LOOSE: 80}
#: Span and frames of the `Viscosity.EXPERIMENT` scenes [s]: the experiment's loose front stops by ~3 s; its
#: dense one has covered 0.8 L_i by 4 s.
LIQUID_TIME_SPAN, LIQUID_FRAMES = 4.0, 80
#: Box length over L_i and box height over the loose column's height.
_BOX_LENGTH, _BOX_HEIGHT = 4.5, 2.0


def lab_viscous_time(packing: Packing | str) -> float:
    """The experiment's viscous time t_V (J19 eq. 11, `scaling.t_viscous`) of the column [s]."""
    return scaling.t_viscous(HEIGHT[Packing(packing)], D_LAB, RHO_P, MU_LAB)


def lab_time(
    t: float, simulated: Scene, packing: Packing | str, viscosity: Viscosity | str = Viscosity.SIMILAR
) -> float:
    """The experiment's time [s] at the simulated time `t` [s] of `simulated`: equal in units of t_V for
    `Viscosity.SIMILAR`, equal in seconds for `Viscosity.EXPERIMENT`."""
    if Viscosity(viscosity) is Viscosity.EXPERIMENT:
        return t
    return t / simulated.regime_time * lab_viscous_time(packing)


def _whole_cells(length: float, cell: float) -> float:
    return math.ceil(length / cell - 1e-9) * cell


def scene(packing: Packing | str, resolution: int = 20, viscosity: Viscosity | str = Viscosity.SIMILAR) -> Scene:
    """The experiment's `packing` run with the dense column at h_i = `resolution` d_p and the liquid's `viscosity`
    chosen by its rule (module docstring); named rondon2011-<packing>-r<resolution>, -mu_lab appended for the
    experiment's viscosity."""
    packing, viscosity = Packing(packing), Viscosity(viscosity)
    d_p = HEIGHT[Packing.DENSE] / resolution
    cell = Numerics.cell_size
    h_i, l_i = HEIGHT[packing] / d_p, LENGTH / d_p
    similar = viscosity is Viscosity.SIMILAR
    mu_f = scaling.similar_viscosity(MU_LAB, D_LAB, d_p) if similar else MU_LAB
    simulated = Scene(
        name=f"rondon2011-{packing.value}-r{resolution}" + ("" if similar else "-mu_lab"),
        column=Column(l_i=l_i, h_i=h_i, solid_fraction=SOLID_FRACTION[packing]),
        domain=Domain(
            L=_whole_cells(_BOX_LENGTH * l_i, cell),
            H=_whole_cells(_BOX_HEIGHT * HEIGHT[Packing.LOOSE] / d_p + Particles.d_b, cell),
        ),
        particles=Particles(
            d_p=d_p,
            rho_p=RHO_P,
            youngs_modulus=STIFFNESS_FACTOR * scaling.similar_youngs_modulus(E_REF, D_REF, d_p),
        ),
        fluid=Fluid(rho_f=RHO_F, mu_f=mu_f),
    )
    if not similar:
        return simulated.replace(numerics={"end_time": LIQUID_TIME_SPAN, "n_frames": LIQUID_FRAMES})
    end = LAB_TIME_SPAN[packing] / lab_viscous_time(packing) * simulated.regime_time
    return simulated.replace(numerics={"end_time": end, "n_frames": FRAMES[packing]})
