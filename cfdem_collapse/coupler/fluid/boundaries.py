"""Boundary conditions of the fluid box: one entry per face, patch names of the project's blockMeshDict.

Patches (case_templates/CFD/system/blockMeshDict.j2): left/right = x 0/L, bottom/top = y 0/H,
front/back = z 0/W. The conditions are those of cfdemSolverPiso's tutorials (e.g. ErgunTestMPI's
0/U and 0/p):

* `Wall` (no-slip, optional tangential wall velocity): U fixedValue, p zeroGradient.
* `Inlet(velocity, alpha=1)`: U fixedValue, p zeroGradient; the face voidfraction is ``alpha``
  (default 1, as ErgunTestMPI's voidfraction fixedValue 1: the velocity is then superficial).
* `Outlet(p=0)`: U zeroGradient, p fixedValue.
* `Periodic()`: cyclic; both faces of the pair must be periodic.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

__all__ = ["BC", "Boundaries", "FaceKind", "Inlet", "Outlet", "PATCH_NAMES", "Periodic", "Vec3", "Wall"]

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Wall:
    """No-slip wall; ``velocity`` is the wall velocity (its normal component must be 0)."""

    velocity: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Inlet:
    """Fixed-value velocity inlet; ``alpha`` is the voidfraction on the face (1: superficial)."""

    velocity: Vec3
    alpha: float = 1.0


@dataclass(frozen=True)
class Outlet:
    """Zero-gradient velocity, fixed kinematic pressure ``p`` [m^2/s^2]."""

    p: float = 0.0


@dataclass(frozen=True)
class Periodic:
    """Cyclic pair (both faces of a direction)."""


BC = Wall | Inlet | Outlet | Periodic

#: Patch names per (direction, side), as in case_templates/CFD/system/blockMeshDict.j2.
PATCH_NAMES = (("left", "right"), ("bottom", "top"), ("front", "back"))


class FaceKind(IntEnum):
    """Integer code of a face's condition, as the compiled kernels read it."""

    PERIODIC = 0
    WALL = 1
    INLET = 2
    OUTLET = 3


_KIND = {Periodic: FaceKind.PERIODIC, Wall: FaceKind.WALL, Inlet: FaceKind.INLET, Outlet: FaceKind.OUTLET}


@dataclass(frozen=True)
class Boundaries:
    """One boundary condition per face of the box (see the module docstring)."""

    left: BC = Wall()
    right: BC = Wall()
    bottom: BC = Wall()
    top: BC = Wall()
    front: BC = Periodic()
    back: BC = Periodic()

    def __post_init__(self) -> None:
        for d, (a, b) in enumerate(PATCH_NAMES):
            pa, pb = isinstance(getattr(self, a), Periodic), isinstance(getattr(self, b), Periodic)
            if pa != pb:
                raise ValueError(f"{a}/{b}: Periodic must be given on both faces")
            for name in (a, b):
                bc = getattr(self, name)
                if isinstance(bc, Wall) and bc.velocity[d] != 0.0:
                    raise ValueError(f"{name}: wall velocity {bc.velocity} must be tangential (component {d} = 0)")
                if isinstance(bc, Inlet) and not 0.0 < bc.alpha <= 1.0:
                    raise ValueError(f"{name}: inlet alpha {bc.alpha} must be in (0, 1]")

    def face(self, d: int, side: int) -> BC:
        return getattr(self, PATCH_NAMES[d][side])

    def periodic(self, d: int) -> bool:
        return isinstance(self.face(d, 0), Periodic)

    @property
    def has_outlet(self) -> bool:
        """True if some face fixes the pressure (else the pressure needs a reference cell)."""
        return any(isinstance(self.face(d, s), Outlet) for d in range(3) for s in (0, 1))

    def kinds(self) -> np.ndarray:
        """(3, 2) `FaceKind` codes per (direction, side)."""
        return np.array([[_KIND[type(self.face(d, s))] for s in (0, 1)] for d in range(3)], dtype=np.int64)

    def velocities(self) -> np.ndarray:
        """(3, 2, 3) velocity of each face (Wall/Inlet value; 0 on outlets and periodic faces)."""
        out = np.zeros((3, 2, 3))
        for d in range(3):
            for s in (0, 1):
                bc = self.face(d, s)
                if isinstance(bc, (Wall, Inlet)):
                    out[d, s] = bc.velocity
        return out

    @classmethod
    def scene_box(cls) -> Boundaries:
        """The collapse scene: walls x = 0, L and y = 0, H; periodic z."""
        return cls()

    @classmethod
    def bed_inflow(cls, u_superficial: float, p_out: float = 0.0, periodic_x: bool = False) -> Boundaries:
        """Superficial inflow +y through the bottom, outlet (p = p_out) at the top; walls or periodic x."""
        side: BC = Periodic() if periodic_x else Wall()
        return cls(left=side, right=side, bottom=Inlet((0.0, u_superficial, 0.0)), top=Outlet(p_out))

    @classmethod
    def channel(cls) -> Boundaries:
        """Plane channel between walls y = 0, H; periodic x and z (drive it with f_expl)."""
        return cls(left=Periodic(), right=Periodic())
