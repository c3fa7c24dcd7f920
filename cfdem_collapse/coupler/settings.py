"""What the built-in coupler's parts share: one frozen settings object, made from the case's CfdPlan.

The Coupler, its Exchange (voidfraction, drag, cell sums) and its FluidSolver (the PISO step) read the same
fluid, the same coupling model and the same continuity form from here, so that the three cannot disagree
(cfdemSolverPiso reads them from one couplingProperties and transportProperties).
"""

from __future__ import annotations

from dataclasses import dataclass

from cfdem_collapse.case.cfd import CfdPlan
from cfdem_collapse.scene.definition import ContinuityForm, ModelType

__all__ = ["CouplingSettings"]


@dataclass(frozen=True, kw_only=True)
class CouplingSettings:
    """The coupled physics of a case.

    rho_f [kg/m^3] and nu [m^2/s]: the fluid (transportProperties); dt [s]: the CFD step; alpha_min: the
    voidfraction's floor (dividedVoidFraction's alphaMin); model_type: couplingProperties' modelType;
    continuity: its useDDTvoidfraction (d(alpha_f)/dt in the continuity equation); buoyancy: whether the
    grains get Archimedes' force (the Archimedes force model among the couplingProperties' forces).
    """

    rho_f: float
    nu: float
    dt: float
    alpha_min: float
    model_type: ModelType = ModelType.A
    continuity: ContinuityForm = ContinuityForm.OFF
    buoyancy: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "model_type", ModelType(self.model_type))
        object.__setattr__(self, "continuity", ContinuityForm(self.continuity))

    @classmethod
    def from_plan(cls, plan: CfdPlan) -> CouplingSettings:
        """The settings of a rendered case (case.cfd.cfd_plan), as its couplingProperties says them."""
        return cls(
            rho_f=plan.rho_f,
            nu=plan.nu,
            dt=plan.dt,
            alpha_min=plan.alpha_min,
            model_type=plan.model_type,
            continuity=plan.ddt_voidfraction,
            buoyancy="Archimedes" in plan.force_model_names,
        )
