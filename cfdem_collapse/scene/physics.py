"""Which solvers and fluid-particle force models a scene needs, and why.

"Simulate only the effects a scene calls for": a dry (or free-fall) scene runs
DEM only, as J19 does for its free-fall cases (section 3.2); an immersed one
runs CFD-DEM with the model-A set of J19 Appendix C (Di Felice drag, pressure
gradient, viscous stress) plus Archimedes buoyancy (model B, `Fluid.model_type`: drag
and Archimedes only, as CFDEM's sanity check level0_Solver.H demands), and gets virtual mass only
where the density ratio makes it non-negligible. Shear lift is flagged where
the settling Reynolds number makes it matter, but cfdemSolverPiso cannot run
CFDEM's MeiLift (it forces an explicit force, which the solver forbids), so it
is reported, not modelled.
"""

from __future__ import annotations

from dataclasses import dataclass

from cfdem_collapse.scene import scaling
from cfdem_collapse.scene.definition import Scene
from cfdem_collapse.scene.scaling import Regime

__all__ = [
    "C_VIRTUAL_MASS",
    "LIFT_REYNOLDS_THRESHOLD",
    "Model",
    "PhysicsPlan",
    "VIRTUAL_MASS_THRESHOLD",
    "select_physics",
]

#: Added-mass coefficient of a sphere.
C_VIRTUAL_MASS = 0.5
#: Virtual mass is modelled when the added mass C_vm rho_f / rho_p exceeds this
#: fraction of the grain's own inertia. Glass in water (J19) gives 0.19: below.
VIRTUAL_MASS_THRESHOLD = 0.25
#: Shear lift is modelled above this settling Reynolds number Re = St / r_rho
#: (J19 eq. 15); below it lift is a small fraction of drag (Saffman 1965 scales
#: as sqrt(Re)). J19's immersed cases have Re = 5 and 0.037: below.
LIFT_REYNOLDS_THRESHOLD = 50.0


@dataclass(frozen=True)
class Model:
    """A force model (CFDEMcoupling name) and the reason it is in the scene."""

    name: str
    reason: str


@dataclass(frozen=True)
class PhysicsPlan:
    """Whether the fluid is solved, and with which force models."""

    fluid: bool
    reason: str
    models: tuple[Model, ...] = ()

    @property
    def model_names(self) -> list[str]:
        return [m.name for m in self.models]


def select_physics(scene: Scene) -> PhysicsPlan:
    """The physics a scene calls for (see module docstring)."""
    if scene.fluid is None:
        return PhysicsPlan(False, "dry scene (no ambient fluid): DEM only")
    regime = scene.regime
    if regime is Regime.FREE_FALL:
        return PhysicsPlan(
            False,
            "free-fall regime (St > 10 and r_rho > 4): the fluid barely acts on the grains, "
            "so the scene runs DEM only, as J19 does for its dry cases",
        )
    p, f = scene.particles, scene.fluid
    re = scaling.reynolds_number(p.d_p, p.rho_p, f.rho_f, f.mu_f)
    models = [Model("DiFeliceDrag", f"{regime.value} regime: drag couples grains and fluid (J19 eqs. C.10-C.12)")]
    if f.model_type == "A":
        models += [
            Model("gradPForce", "pressure gradient of the flow (model A, J19 eq. C.2a)"),
            Model("viscForce", "divergence of the fluid stress (model A, J19 eq. C.2a)"),
        ]
    if f.archimedes:
        models.append(
            Model(
                "Archimedes",
                "buoyancy -rho_f V_p g: cfdemSolverPiso has no gravity in the fluid, so its p excludes the "
                "hydrostatic part and gradPForce does not carry it",
            )
        )
    added_mass = C_VIRTUAL_MASS * f.rho_f / p.rho_p
    if added_mass > VIRTUAL_MASS_THRESHOLD:
        models.append(
            Model("virtualMassForce", f"added mass {added_mass:.2f} of the grain inertia > {VIRTUAL_MASS_THRESHOLD}")
        )
    skipped = []
    if not f.archimedes:
        skipped.append("buoyancy (fluid.archimedes = false: the grains sink with their full weight; not physical)")
    if added_mass <= VIRTUAL_MASS_THRESHOLD:
        skipped.append(f"virtual mass ({added_mass:.2f} of grain inertia <= {VIRTUAL_MASS_THRESHOLD})")
    if re <= LIFT_REYNOLDS_THRESHOLD:
        skipped.append(f"lift (Re = {re:.3g} <= {LIFT_REYNOLDS_THRESHOLD:g})")
    else:
        skipped.append(
            f"lift, although Re = {re:.3g} > {LIFT_REYNOLDS_THRESHOLD:g} makes it matter: "
            "CFDEM's MeiLift cannot run in cfdemSolverPiso (WARNING)"
        )
    reason = f"{regime.value} regime: CFD-DEM"
    if skipped:
        reason += "; not modelled: " + ", ".join(skipped)
    return PhysicsPlan(True, reason, tuple(models))
