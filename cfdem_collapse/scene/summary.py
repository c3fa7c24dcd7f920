"""Dimensionless summary of a scene: what `collapse scale` prints."""

from __future__ import annotations

from dataclasses import asdict, dataclass

from cfdem_collapse.scene import presets, scaling
from cfdem_collapse.scene.definition import Fluid, Scene
from cfdem_collapse.scene.physics import select_physics
from cfdem_collapse.scene.scaling import CASSAR

__all__ = ["Summary", "similar_scenes", "summarize", "table1"]


@dataclass(frozen=True)
class Summary:
    """St, r_rho, Re (J19 eqs. 13-15), time scales (eqs. 10-12) and regime of a scene."""

    id: str
    regime: str
    regime_cassar: str
    d_p: float
    mu_f: float
    rho_f: float
    E: float
    St: float
    r_rho: float
    Re: float
    t_F: float
    t_I: float
    t_V: float
    regime_time: float
    dt: float
    dt_limit: float
    dt_limit_reason: str
    physics: str
    models: list[str]

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


def summarize(scene: Scene, ambient: Fluid | None = None) -> Summary:
    """Summary of a scene; `ambient` gives the fluid used for St of a dry scene (air in J19)."""
    fluid = scene.fluid or ambient or presets.AIR
    p = scene.particles
    st = scaling.stokes_number(p.d_p, p.rho_p, fluid.rho_f, fluid.mu_f)
    r_rho = scaling.density_ratio(p.rho_p, fluid.rho_f)
    limit = scene.step_limit
    plan = select_physics(scene)
    return Summary(
        id=scene.name,
        regime=scaling.classify(st, r_rho).value,
        regime_cassar=scaling.classify(st, r_rho, CASSAR).value,
        d_p=p.d_p,
        mu_f=fluid.mu_f,
        rho_f=fluid.rho_f,
        E=p.youngs_modulus,
        St=st,
        r_rho=r_rho,
        Re=st / r_rho,
        t_F=scaling.t_free_fall(scene.h_i, p.rho_p, fluid.rho_f),
        t_I=scaling.t_inertial(scene.h_i, p.d_p, p.rho_p, fluid.rho_f),
        t_V=scaling.t_viscous(scene.h_i, p.d_p, p.rho_p, fluid.mu_f),
        regime_time=scene.regime_time,
        dt=scene.dt,
        dt_limit=limit.limit,
        dt_limit_reason=limit.governed_by,
        physics=plan.reason,
        models=plan.model_names,
    )


def table1(resolution: int = presets.PAPER_RESOLUTION) -> list[Summary]:
    """J19 Table 1 recomputed (nine cases)."""
    return [summarize(scene, fluid) for scene, fluid in presets.table1(resolution)]


def similar_scenes(scene: Scene) -> list[Scene]:
    """The scene carried to the three preset sizes by the similarity rules (eqs. 16, 23)."""
    p = scene.particles
    out = []
    for size, d_p in presets.SIZES.items():
        fluid = (
            None
            if scene.fluid is None
            else Fluid(scene.fluid.rho_f, scaling.similar_viscosity(scene.fluid.mu_f, p.d_p, d_p))
        )
        particles = {"d_p": d_p, "youngs_modulus": scaling.similar_youngs_modulus(p.youngs_modulus, p.d_p, d_p)}
        out.append(scene.replace(name=f"{scene.name}->{size}", particles=particles, fluid=fluid, numerics={"dt": None}))
    return out
