"""Time scales, dimensionless numbers, flow regimes and similarity rules.

Everything here follows section 2 of Jing, Yang, Kwok & Sobral (2019),
"Flow regimes and dynamic similarity of immersed granular collapse"
(referred to as *J19* below), plus the DEM stability limits of the Hertz
contact model of its Appendix C.2. SI units throughout.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

__all__ = [
    "CASSAR",
    "COURRECH_DU_PONT",
    "C_D_INERTIAL",
    "DEFAULT_DT_SAFETY",
    "G",
    "HERTZ_FRACTION",
    "RAYLEIGH_FRACTION",
    "Regime",
    "RegimeBoundaries",
    "StepLimit",
    "classify",
    "dem_step_limit",
    "density_ratio",
    "hertz_contact_time",
    "rayleigh_time",
    "reduced_gravity",
    "reynolds_number",
    "similar_linear_contact",
    "similar_viscosity",
    "similar_youngs_modulus",
    "stokes_number",
    "t_free_fall",
    "t_inertial",
    "t_viscous",
    "tau_free_fall",
    "tau_inertial",
    "tau_viscous",
    "terminal_velocity_inertial",
    "terminal_velocity_viscous",
]

#: Gravitational acceleration (m/s^2).
G = 9.81

#: Drag coefficient assumed at the inertial plateau (J19 eq. 9, after
#: Courrech du Pont et al. 2003); it makes r_rho = sqrt(rho_p / rho_f).
C_D_INERTIAL = 2.0 / 3.0


def reduced_gravity(rho_p: float, rho_f: float, g: float = G) -> float:
    """Reduced gravity g' = (rho_p - rho_f) / rho_p * g (J19 eq. 3)."""
    return (rho_p - rho_f) / rho_p * g


def tau_free_fall(d_p: float, rho_p: float, rho_f: float, g: float = G) -> float:
    """Free-fall time over one diameter, tau_F = sqrt(2 d_p / g') (J19 eq. 2)."""
    return math.sqrt(2.0 * d_p / reduced_gravity(rho_p, rho_f, g))


def tau_viscous(d_p: float, rho_p: float, mu_f: float) -> float:
    """Stokes response time tau_V = rho_p d_p^2 / (18 mu_f) (J19 eq. 6)."""
    return rho_p * d_p**2 / (18.0 * mu_f)


def terminal_velocity_inertial(
    d_p: float, rho_p: float, rho_f: float, c_d: float = C_D_INERTIAL, g: float = G
) -> float:
    """Inertial terminal velocity v_tI = sqrt(4 g d_p (rho_p - rho_f) / (3 C_d rho_f)) (J19 eq. 8).

    With the default C_d = 2/3 this is sqrt(2 g d_p (rho_p - rho_f) / rho_f).
    """
    return math.sqrt(4.0 * g * d_p * (rho_p - rho_f) / (3.0 * c_d * rho_f))


def tau_inertial(d_p: float, rho_p: float, rho_f: float, c_d: float = C_D_INERTIAL, g: float = G) -> float:
    """Inertial response time tau_I = rho_p / ((rho_p - rho_f) g) * v_tI (J19 eq. 9)."""
    v_t = terminal_velocity_inertial(d_p, rho_p, rho_f=rho_f, c_d=c_d, g=g)
    return rho_p / ((rho_p - rho_f) * g) * v_t


def terminal_velocity_viscous(d_p: float, rho_p: float, rho_f: float, mu_f: float, g: float = G) -> float:
    """Stokes terminal velocity v_tV = (rho_p - rho_f) g d_p^2 / (18 mu_f) (J19 eq. 5)."""
    return (rho_p - rho_f) * g * d_p**2 / (18.0 * mu_f)


def t_free_fall(h_i: float, rho_p: float, rho_f: float, g: float = G) -> float:
    """Macroscopic free-fall time t_F = sqrt(2 h_i / g') (J19 eq. 10)."""
    return math.sqrt(2.0 * h_i / reduced_gravity(rho_p, rho_f, g))


def t_viscous(h_i: float, d_p: float, rho_p: float, mu_f: float) -> float:
    """Macroscopic viscous time t_V = 18 mu_f h_i / (rho_p d_p^2) (J19 eq. 11).

    J19 writes t_V = h_i / v_tV but keeps rho_p (not Delta rho) in the final
    form; we follow the printed final form, which the paper uses for Fig. 7.
    """
    return 18.0 * mu_f * h_i / (rho_p * d_p**2)


def t_inertial(h_i: float, d_p: float, rho_p: float, rho_f: float, c_d: float = C_D_INERTIAL, g: float = G) -> float:
    """Macroscopic inertial time t_I = h_i / v_tI (J19 eq. 12)."""
    return h_i / terminal_velocity_inertial(d_p, rho_p, rho_f=rho_f, c_d=c_d, g=g)


def stokes_number(d_p: float, rho_p: float, rho_f: float, mu_f: float, g: float = G) -> float:
    """St = tau_V / tau_F = rho_p d_p^2 / (18 mu_f) sqrt(g' / (2 d_p)) (J19 eq. 13)."""
    return tau_viscous(d_p, rho_p, mu_f) / tau_free_fall(d_p, rho_p, rho_f, g)


def density_ratio(rho_p: float, rho_f: float, c_d: float = C_D_INERTIAL) -> float:
    """r_rho = tau_I / tau_F (J19 eq. 14).

    For a general C_d this is sqrt(rho_p / rho_f) sqrt(2 / (3 C_d)), which
    reduces to the paper's sqrt(rho_p / rho_f) for C_d = 2/3.
    """
    return math.sqrt(rho_p / rho_f) * math.sqrt(2.0 / (3.0 * c_d))


def reynolds_number(
    d_p: float, rho_p: float, rho_f: float, mu_f: float, c_d: float = C_D_INERTIAL, g: float = G
) -> float:
    """Re = tau_V / tau_I = St / r_rho (J19 eq. 15)."""
    return stokes_number(d_p, rho_p, rho_f=rho_f, mu_f=mu_f, g=g) / density_ratio(rho_p, rho_f, c_d)


# --- flow regimes -----------------------------------------------------------


class Regime(StrEnum):
    """The three flow regimes of J19 section 2.2 (free-fall, fluid-inertial, viscous)."""

    FREE_FALL = "free-fall"
    INERTIAL = "inertial"
    VISCOUS = "viscous"


@dataclass(frozen=True)
class RegimeBoundaries:
    """Regime boundaries in the (St, r_rho) plane (J19 Fig. 1).

    Free-fall: St > st and r_rho > r_rho; otherwise viscous where
    Re = St / r_rho < re, inertial where Re >= re. The three lines meet at
    (st, r_rho) when re = st / r_rho.
    """

    name: str
    st: float
    r_rho: float
    re: float


#: Boundaries found experimentally in wet granular avalanches (Courrech du Pont et al. 2003).
COURRECH_DU_PONT = RegimeBoundaries("Courrech du Pont et al. (2003)", st=10.0, r_rho=4.0, re=2.5)
#: Conceptual boundaries for submarine chute flows (Cassar et al. 2005).
CASSAR = RegimeBoundaries("Cassar et al. (2005)", st=1.0, r_rho=1.0, re=1.0)


def classify(st: float, r_rho: float, boundaries: RegimeBoundaries = COURRECH_DU_PONT) -> Regime:
    """Flow regime of a point (St, r_rho) of the phase diagram (J19 Fig. 1)."""
    if st > boundaries.st and r_rho > boundaries.r_rho:
        return Regime.FREE_FALL
    if st / r_rho < boundaries.re:
        return Regime.VISCOUS
    return Regime.INERTIAL


# --- similarity rules -------------------------------------------------------


def similar_viscosity(mu_ref: float, d_ref: float, d_p: float) -> float:
    """Viscosity keeping St and r_rho at another size: mu_1/mu_2 = (d_1/d_2)^1.5 (J19 eq. 16)."""
    return mu_ref * (d_p / d_ref) ** 1.5


def similar_youngs_modulus(e_ref: float, d_ref: float, d_p: float) -> float:
    """Young's modulus keeping the dimensionless Hertz stiffness: E_1/E_2 = d_1/d_2 (J19 eq. 23).

    The coefficient of restitution is kept constant (same equation).
    """
    return e_ref * d_p / d_ref


def similar_linear_contact(k_ref: float, gamma_ref: float, d_ref: float, d_p: float) -> tuple[float, float]:
    """Linear spring-dashpot scaling k ~ d^2, gamma ~ d^2.5 (J19 eq. 21)."""
    ratio = d_p / d_ref
    return k_ref * ratio**2, gamma_ref * ratio**2.5


# --- DEM stability (Hertz contact, J19 Appendix C.2) -------------------------

#: Fraction of the Rayleigh time allowed as DEM step (the usual criterion, and
#: the threshold at which LIGGGHTS' fix check/timestep/gran warns).
RAYLEIGH_FRACTION = 0.2
#: Fraction of the Hertz contact duration allowed as DEM step: at least five
#: steps per collision (velocity Verlet is unstable above ~0.64 of it).
HERTZ_FRACTION = 0.2
#: Safety factor of the default step on the stability limit. With it, the
#: medium-size preset at the paper's resolution gets 1.0e-6 s, the paper's step.
DEFAULT_DT_SAFETY = 0.7


def rayleigh_time(radius: float, rho_p: float, youngs_modulus: float, poisson_ratio: float) -> float:
    """Rayleigh-wave time T_R = pi R sqrt(rho / G) / (0.1631 nu + 0.8766).

    G = E / (2 (1 + nu)) is the shear modulus (Li, Xu & Thornton 2005).
    """
    shear_modulus = youngs_modulus / (2.0 * (1.0 + poisson_ratio))
    return math.pi * radius * math.sqrt(rho_p / shear_modulus) / (0.1631 * poisson_ratio + 0.8766)


def hertz_contact_time(
    radius: float, rho_p: float, youngs_modulus: float, poisson_ratio: float, impact_velocity: float
) -> float:
    """Duration of an elastic Hertz collision of two equal spheres.

    t_H = 2.868 (m_eff^2 / (R_eff E_eff^2 v))^(1/5) (Johnson 1985), with
    m_eff = m/2, R_eff = R/2 and 1/E_eff = 2 (1 - nu^2) / E as in J19 eq. C.7.
    """
    mass = rho_p * 4.0 / 3.0 * math.pi * radius**3
    m_eff, r_eff = mass / 2.0, radius / 2.0
    e_eff = youngs_modulus / (2.0 * (1.0 - poisson_ratio**2))
    return 2.868 * (m_eff**2 / (r_eff * e_eff**2 * impact_velocity)) ** 0.2


@dataclass(frozen=True)
class StepLimit:
    """DEM step limit of a scene and what sets it."""

    rayleigh_time: float
    hertz_time: float
    impact_velocity: float
    limit: float
    default: float

    @property
    def governed_by(self) -> str:
        """Which criterion sets the limit, as a phrase for messages."""
        if RAYLEIGH_FRACTION * self.rayleigh_time <= HERTZ_FRACTION * self.hertz_time:
            return f"{RAYLEIGH_FRACTION:g} x Rayleigh time {self.rayleigh_time:.3g} s"
        return f"{HERTZ_FRACTION:g} x Hertz contact time {self.hertz_time:.3g} s at {self.impact_velocity:.3g} m/s"


def dem_step_limit(
    r_min: float, rho_p: float, youngs_modulus: float, poisson_ratio: float, h_i: float, g: float = G
) -> StepLimit:
    """Stable DEM step for a column of height h_i made of spheres of smallest radius r_min.

    The limit is min(0.2 T_R, 0.2 t_H) with t_H evaluated at the largest
    impact velocity the collapse can produce, sqrt(2 g h_i); the default step
    is DEFAULT_DT_SAFETY times the limit.
    """
    v_impact = math.sqrt(2.0 * g * h_i)
    t_r = rayleigh_time(r_min, rho_p, youngs_modulus, poisson_ratio)
    t_h = hertz_contact_time(
        r_min, rho_p, youngs_modulus=youngs_modulus, poisson_ratio=poisson_ratio, impact_velocity=v_impact
    )
    limit = min(RAYLEIGH_FRACTION * t_r, HERTZ_FRACTION * t_h)
    return StepLimit(t_r, t_h, impact_velocity=v_impact, limit=limit, default=DEFAULT_DT_SAFETY * limit)
