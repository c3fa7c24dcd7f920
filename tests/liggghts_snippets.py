"""LIGGGHTS input snippets shared by the tests' own small scenes (the rendered cases use case_templates/)."""

from __future__ import annotations


def granular_box(box: tuple[float, float, float], boundary: str = "f f p", neighbor: float = 5e-4) -> str:
    """units, atom style (with the map the coupling fixes need) and a box [0, L] x [0, H] x [0, W]."""
    L, H, W = box
    return f"""units si
atom_style granular
atom_modify map array
boundary {boundary}
newton off
communicate single vel yes
region box block 0 {L} 0 {H} 0 {W} units box
create_box 1 box
neighbor {neighbor} bin
"""


def hertz(
    dt: float, youngs_modulus: float = 5e6, poisson: float = 0.24, restitution: float = 0.5, friction: float = 0.5
) -> str:
    """One material type with Hertz contacts and tangential history, and the time step."""
    return f"""fix m1 all property/global youngsModulus peratomtype {youngs_modulus}
fix m2 all property/global poissonsRatio peratomtype {poisson}
fix m3 all property/global coefficientRestitution peratomtypepair 1 {restitution}
fix m4 all property/global coefficientFriction peratomtypepair 1 {friction}
pair_style gran model hertz tangential history
pair_coeff * *
timestep {dt!r}
"""


def free_grains(dt: float = 1e-5) -> str:
    """Eight 2 mm grains on a 4 mm lattice in a 20 x 20 x 4 mm box, apart from each other and the walls."""
    return (
        granular_box((0.02, 0.02, 0.004))
        + hertz(dt)
        + """lattice sc 0.004
region seed block 0.002 0.018 0.008 0.012 0 0.004 units box
create_atoms 1 region seed
set group all diameter 0.002 density 2650
"""
    )
