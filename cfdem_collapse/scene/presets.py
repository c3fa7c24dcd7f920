"""The nine test cases of J19 Table 1, keyed by regime and size, at any resolution.

Fluid viscosities are not copied from Table 1 but derived from the similarity
rule mu_f = mu_f,M (d_p / d_M)^1.5 (J19 eq. 16) around the medium case,
because Table 1's mu_f column is rounded (IS: 0.09 mPa s printed, 0.0894 by
the rule; the rule is what keeps St constant, giving St = 8.14 for IS where
the rounded value gives 8.09). Young's modulus follows E ~ d_p (eq. 23).

The free-fall cases are dry (DEM only), as in the paper; their St, r_rho and
Re are those of air. Table 1 prints the air viscosity as 0.18 mPa s, but its
St values (6403, 572.69, 51.22) are only reproduced by the physical air
viscosity 1.8e-5 Pa s (0.018 mPa s), which we use.
"""

from __future__ import annotations

import math
from enum import StrEnum

from cfdem_collapse.scene import scaling
from cfdem_collapse.scene.definition import Column, Domain, Fluid, Numerics, Particles, Scene, SceneError
from cfdem_collapse.scene.scaling import Regime

__all__ = [
    "AIR",
    "DEFAULT_RESOLUTION",
    "D_REF",
    "E_REF",
    "LETTER",
    "MIN_RESOLUTION",
    "PAPER_RESOLUTION",
    "REFERENCE_FLUID",
    "SIZES",
    "Size",
    "domain_for",
    "parse_regime",
    "parse_size",
    "preset",
    "preset_fluid",
    "table1",
]


class Size(StrEnum):
    """The three particle sizes of J19 Table 1: large, medium, small."""

    L = "L"
    M = "M"
    S = "S"


#: Particle diameters of the three sizes (J19 Table 1).
SIZES = {Size.L: 5e-3, Size.M: 1e-3, Size.S: 0.2e-3}
#: Medium-size reference values (J19 Table 1, d_p = 1 mm).
D_REF = SIZES[Size.M]
E_REF = 2.5e8
#: Air at room temperature: rho = 1.2 kg/m^3, mu = 1.8e-5 Pa s.
AIR = Fluid(rho_f=1.2, mu_f=1.8e-5)
#: Medium-size fluids of the immersed regimes (J19 Table 1): water and a 134x more viscous liquid.
REFERENCE_FLUID = {Regime.INERTIAL: Fluid(rho_f=1000.0, mu_f=1e-3), Regime.VISCOUS: Fluid(rho_f=1000.0, mu_f=0.134)}
LETTER = {Regime.FREE_FALL: "F", Regime.INERTIAL: "I", Regime.VISCOUS: "V"}

#: h_i / d_p of the paper (J19 section 3.1).
PAPER_RESOLUTION = 30
#: Default resolution of `collapse render/run`: coarse, for quick looks and tests.
DEFAULT_RESOLUTION = 10
#: Coarsest column: below 4 diameters the column has no interior (a grain and its walls).
MIN_RESOLUTION = 4


def parse_regime(name: str) -> Regime:
    """The Regime of a name (free-fall, inertial, viscous); SceneError naming the choices otherwise."""
    try:
        return Regime(name)
    except ValueError:
        choices = "|".join(r.value for r in Regime)
        raise SceneError(
            f"unknown preset regime {name!r}: choose one of {choices}", value=name, limit=choices
        ) from None


def parse_size(name: str) -> Size:
    """The Size of a name (L, M, S); SceneError naming the choices otherwise."""
    try:
        return Size(name)
    except ValueError:
        choices = "|".join(s.value for s in Size)
        raise SceneError(f"unknown preset size {name!r}: choose one of {choices}", value=name, limit=choices) from None


def preset_fluid(regime: Regime, d_p: float) -> Fluid:
    """Ambient fluid of a preset: air for free-fall, otherwise the similar fluid of eq. 16."""
    if regime is Regime.FREE_FALL:
        return AIR
    ref = REFERENCE_FLUID[regime]
    return Fluid(rho_f=ref.rho_f, mu_f=scaling.similar_viscosity(ref.mu_f, D_REF, d_p))


def domain_for(resolution: int, cell_size: float = Numerics.cell_size) -> Domain:
    """Box of the paper scaled to a column of `resolution` diameters.

    L = 5 h_i and H = 8/3 h_i as in J19 (150 and 80 d_p at h_i = 30 d_p),
    rounded up to whole CFD cells; the periodic width stays W = 10 d_p.
    """

    def whole_cells(length: float) -> float:
        return math.ceil(length / cell_size - 1e-9) * cell_size

    return Domain(L=whole_cells(5.0 * resolution), H=whole_cells(8.0 * resolution / 3.0), W=10.0)


def preset(regime: str | Regime, size: str | Size, resolution: int = DEFAULT_RESOLUTION) -> Scene:
    """Scene of Table 1 case (regime, size) with h_i = l_i = resolution x d_p.

    Every dimensionless group of the case (St, r_rho, Re, aspect ratio,
    E/(rho_p g d_p)) is kept; only the number of grains changes.
    """
    regime = parse_regime(regime) if not isinstance(regime, Regime) else regime
    size = parse_size(size) if not isinstance(size, Size) else size
    if resolution < MIN_RESOLUTION:
        raise SceneError(
            f"resolution = {resolution!r}: must be >= {MIN_RESOLUTION} particle diameters per column height",
            field="resolution",
            value=resolution,
            limit=f">= {MIN_RESOLUTION}",
        )
    d_p = SIZES[size]
    particles = Particles(d_p=d_p, youngs_modulus=scaling.similar_youngs_modulus(E_REF, D_REF, d_p))
    fluid = preset_fluid(regime, d_p)
    return Scene(
        name=f"{LETTER[regime]}{size.value}",
        column=Column(l_i=float(resolution), h_i=float(resolution)),
        domain=domain_for(resolution),
        particles=particles,
        fluid=None if regime is Regime.FREE_FALL else fluid,
        numerics=Numerics(),
    )


def table1(resolution: int = PAPER_RESOLUTION) -> list[tuple[Scene, Fluid]]:
    """The nine cases with their ambient fluid (air for the dry ones)."""
    out = []
    for regime in Regime:
        for size, d_p in SIZES.items():
            out.append((preset(regime, size, resolution), preset_fluid(regime, d_p)))
    return out
