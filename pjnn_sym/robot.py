"""Stage 1 — the robot description (paper Section III).

A robot is a serial chain of rigid links. Link ``i`` hangs on joint ``i``; the joint is placed
in the frame of link ``i-1`` (the base frame for ``i = 0``) by a fixed translation ``origin_xyz``
and a fixed rotation ``origin_rpy`` (roll-pitch-yaw, ``R = Rz(yaw) Ry(pitch) Rx(roll)``, as in
URDF), and moves about (revolute) or along (prismatic) its ``axis`` expressed in that placed
frame. Link ``i``'s frame is the joint frame after the joint's motion; its centre of mass
``com`` and inertia tensor ``inertia`` (about the centre of mass) are expressed in it.

The joint coordinates are the joint angles (rad) and displacements (m) themselves. Exactly one
joint is passive, and it is the last one (paper eq. (3): ``q = [q_a; q_b]``, ``q_b = q_n``).

Everything is validated at construction; every rejection names the field, the value and what
would be valid.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from . import validate
from .errors import ValidationError

JOINT_TYPES = ("revolute", "prismatic")
MAX_JOINTS = 12  # joints of one chain (docs/limits.md: derivation time against n)

Vector3 = tuple[float, float, float]
Matrix3 = tuple[Vector3, Vector3, Vector3]

ZERO3: Vector3 = (0.0, 0.0, 0.0)
ZERO33: Matrix3 = (ZERO3, ZERO3, ZERO3)


def _as_vector3(name: str, value: object) -> Vector3:
    array = validate.check_array(name, value, (3,))
    return tuple(float(v) for v in array)  # type: ignore[return-value]


def _as_matrix3(name: str, value: object) -> Matrix3:
    array = validate.check_array(name, value, (3, 3))
    return tuple(tuple(float(v) for v in row) for row in array)  # type: ignore[return-value]


def check_inertia(name: str, value: object) -> Matrix3:
    """A physically realisable inertia tensor about the centre of mass (kg·m²).

    Symmetric, positive semi-definite, and its principal moments satisfy the triangle
    inequality ``I_1 + I_2 >= I_3`` (for every ordering) that any real mass distribution obeys.
    """
    matrix = validate.check_spd(name, value, 3, semidefinite=True)
    principal = np.sort(np.linalg.eigvalsh(matrix))
    tolerance = 1e-9 * max(float(principal[-1]), 1e-300)
    if principal[0] + principal[1] < principal[2] - tolerance:
        raise ValidationError(
            name,
            "principal moments " + np.array2string(principal, precision=6)
            + " violate the triangle inequality I1 + I2 >= I3",
            "an inertia tensor of a real body (each principal moment at most the sum of the "
            "other two)")
    return _as_matrix3(name, matrix)


@dataclass(frozen=True)
class Link:
    """One joint and the rigid link it moves.

    Parameters
    ----------
    name : str
        Identifier of the link and its joint (used in symbols and messages).
    joint : {"revolute", "prismatic"}
        Joint type.
    axis : 3-vector
        Joint axis in the placed joint frame; normalised at construction (must be non-zero).
    mass : float
        Link mass in kg, > 0.
    com : 3-vector
        Centre of mass in the link frame, m.
    inertia : 3x3
        Inertia tensor about the centre of mass, in the link frame, kg·m².
    origin_xyz, origin_rpy : 3-vectors
        Placement of the joint in the parent link's frame: translation (m) and roll-pitch-yaw
        (rad).
    actuated : bool
        False for the passive joint (exactly one, the last).
    damping, friction : float
        The joint's viscous (N·s/m or N·m·s/rad) and Coulomb (N or N·m) friction, >= 0 (a
        URDF's ``<dynamics damping friction>``). They are not part of the Lagrangian model the
        controller is designed on: the certificate's plant has them (``envelope.viscous``,
        ``envelope.coulomb`` default to them).
    """

    name: str
    joint: str
    axis: Vector3
    mass: float
    com: Vector3 = ZERO3
    inertia: Matrix3 = ZERO33
    origin_xyz: Vector3 = ZERO3
    origin_rpy: Vector3 = ZERO3
    actuated: bool = True
    damping: float = 0.0
    friction: float = 0.0
    index: int | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        where = self._where()
        validate.check_identifier(f"{where}.name", self.name)
        validate.check_choice(f"{where}.joint", self.joint, JOINT_TYPES)
        axis = np.array(_as_vector3(f"{where}.axis", self.axis))
        norm = float(np.linalg.norm(axis))
        if norm < 1e-12:
            raise ValidationError(f"{where}.axis", f"{tuple(axis)} has zero length",
                                  "a non-zero 3-vector (it is normalised)")
        object.__setattr__(self, "axis", tuple(float(v) for v in axis / norm))
        object.__setattr__(self, "mass", validate.check_positive(f"{where}.mass", self.mass, "kg"))
        object.__setattr__(self, "com", _as_vector3(f"{where}.com", self.com))
        object.__setattr__(self, "inertia", check_inertia(f"{where}.inertia", self.inertia))
        object.__setattr__(self, "origin_xyz", _as_vector3(f"{where}.origin_xyz", self.origin_xyz))
        object.__setattr__(self, "origin_rpy", _as_vector3(f"{where}.origin_rpy", self.origin_rpy))
        for key, unit in (("damping", "N s/m or N m s/rad"), ("friction", "N or N m")):
            value = validate.check_real(f"{where}.{key}", getattr(self, key))
            if value < 0.0:
                raise ValidationError(f"{where}.{key}", f"{value!r} {unit} is negative",
                                      f"a {key} >= 0 ({unit})")
            object.__setattr__(self, key, value)
        if not isinstance(self.actuated, bool):
            raise ValidationError(f"{where}.actuated", f"{self.actuated!r} is not a bool",
                                  "True (actuated) or False (passive)")

    def _where(self) -> str:
        label = f" ({self.name})" if isinstance(self.name, str) else ""
        return f"links[{self.index}]{label}" if self.index is not None else f"link{label}"

    @property
    def is_revolute(self) -> bool:
        return self.joint == "revolute"


@dataclass(frozen=True)
class Robot:
    """A validated serial chain whose last joint is passive.

    Parameters
    ----------
    name : str
        Identifier of the robot.
    links : sequence of Link
        From the base outwards; at least two, all actuated but the last.
    gravity : 3-vector
        Gravitational acceleration in the base frame, m/s² (e.g. ``(0, 0, -9.81)``).
    """

    name: str
    links: tuple[Link, ...]
    gravity: Vector3 = (0.0, 0.0, -9.81)

    def __post_init__(self) -> None:
        validate.check_identifier("robot.name", self.name)
        if isinstance(self.links, (str, bytes)) or not hasattr(self.links, "__iter__"):
            raise ValidationError("robot.links", f"{self.links!r} is not a sequence of Link",
                                  "a sequence of at least two Link")
        links = tuple(self.links)
        if len(links) < 2:
            raise ValidationError("robot.links", f"has {len(links)} link(s)",
                                  "at least two links (n-1 >= 1 actuated joints and one passive)")
        if len(links) > MAX_JOINTS:
            raise ValidationError("robot.links", f"has {len(links)} links (the symbolic "
                                  "derivation's time and code grow steeply with the joints)",
                                  f"at most {MAX_JOINTS} joints")
        indexed = []
        for i, link in enumerate(links):
            if not isinstance(link, Link):
                raise ValidationError(f"robot.links[{i}]", f"{link!r} is not a Link", "a Link")
            indexed.append(dataclasses.replace(link, index=i))
        names = [link.name for link in indexed]
        for i, name in enumerate(names):
            if name in names[:i]:
                raise ValidationError(f"robot.links[{i}].name", f"{name!r} is used twice",
                                      "unique link names")
        passive = [i for i, link in enumerate(indexed) if not link.actuated]
        last = len(indexed) - 1
        if passive != [last]:
            where = (f"robot.links[{passive[0]}] ({names[passive[0]]}).actuated" if passive and
                     passive[0] != last else f"robot.links[{last}] ({names[last]}).actuated")
            raise ValidationError(
                where,
                f"passive joints are {[names[i] for i in passive] or 'none'}",
                "exactly one passive joint (actuated=False), the last of the chain")
        object.__setattr__(self, "links", tuple(indexed))
        object.__setattr__(self, "gravity", _as_vector3("robot.gravity", self.gravity))

    @property
    def n(self) -> int:
        """Number of joints ``n`` (``n-1`` actuated, one passive)."""
        return len(self.links)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(link.name for link in self.links)

    def as_dict(self) -> dict:
        """A JSON-ready description with units (used by the manifest and reports)."""
        return {
            "name": self.name,
            "gravity_m_per_s2": list(self.gravity),
            "links": [
                {
                    "name": link.name,
                    "joint": link.joint,
                    "actuated": link.actuated,
                    "axis": list(link.axis),
                    "origin_xyz_m": list(link.origin_xyz),
                    "origin_rpy_rad": list(link.origin_rpy),
                    "mass_kg": link.mass,
                    "com_m": list(link.com),
                    "inertia_kg_m2": [list(row) for row in link.inertia],
                }
                for link in self.links
            ],
        }


def rod_inertia(mass: float, length: float, along: str = "x") -> Matrix3:
    """Inertia tensor (kg·m²) of a thin uniform rod about its centre, lying along an axis.

    ``m L² / 12`` about the two axes normal to the rod, zero about the rod itself.
    """
    moment = mass * length ** 2 / 12.0
    diagonal = {"x": (0.0, moment, moment), "y": (moment, 0.0, moment),
                "z": (moment, moment, 0.0)}[validate.check_choice("along", along, "xyz")]
    return tuple(tuple(diagonal[i] if i == j else 0.0 for j in range(3))
                 for i in range(3))  # type: ignore[return-value]


def planar_inertia(moment: float) -> Matrix3:
    """Inertia tensor (kg·m²) of a link moving in the x-y plane with moment ``moment`` about z.

    Modelled as a thin body along x (``diag(0, I, I)``), which is realisable for any ``I >= 0``.
    """
    return ((0.0, 0.0, 0.0), (0.0, moment, 0.0), (0.0, 0.0, moment))
