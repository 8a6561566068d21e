"""Import a robot from a URDF file (``pjnn-sym urdf`` and :func:`robot_from_urdf`).

The URDF is parsed strictly by lxml (no recovery from errors, no DTD, no entity expansion, no
network access), read by ``yourdfpy`` (no scene graph, no meshes: missing mesh files do not
matter) and turned into a :class:`~pjnn_sym.robot.Robot` with these conventions:

* **XML.** A document that is not well-formed, has a ``DOCTYPE`` (an internal or external DTD,
  hence any entity declaration) or uses an entity other than the five predefined ones
  (``&amp;`` ``&lt;`` ``&gt;`` ``&quot;`` ``&apos;``) and character references is rejected:
  nothing in it is read with a value other than the one written.
* **Chain.** The root is the link that is no joint's child; the base frame of the robot is the
  root link's frame. The movable joints (revolute, continuous, prismatic) must form one serial
  path from the root; fixed joints may appear anywhere, including side branches (sensor and
  tool frames), because they only glue links into rigid bodies.
* **Rigid bodies.** The links joined by fixed joints form one body. The body a movable joint
  moves starts at the joint's child link, whose frame is the body frame (our link frame). The
  body holding the root is the fixed base; its inertia does not enter the dynamics. Bodies fixed
  after the passive joint belong to the passive link.
* **Inertia.** The inertial of every link of a body is moved into the body frame: the masses
  add, the centre of mass is the mass-weighted mean, and the inertia tensors about it follow from
  rotating each link's tensor (``R I Rᵀ`` with ``R`` the rotation of its ``<inertial>`` frame)
  and the parallel-axis theorem. A moving body needs a positive mass.
* **Joint placement.** The transforms of the fixed joints between a body frame and the parent
  link of the next movable joint are composed with that joint's ``<origin>``; the composed
  rotation becomes ``origin_rpy`` (``R = Rz(yaw) Ry(pitch) Rx(roll)``, the URDF convention) by
  :func:`rpy_from_matrix`, which stays exact at gimbal lock. The joint ``<axis>`` (default
  ``(1, 0, 0)``) is kept in the joint frame and normalised.
* **Coordinates.** ``revolute`` and ``continuous`` joints become ``"revolute"`` (angle in rad),
  ``prismatic`` stays ``"prismatic"`` (displacement in m); zero is the URDF's zero
  configuration. ``floating`` and ``planar`` joints and movable joints with ``<mimic>`` are
  rejected (a ``<mimic>`` on a fixed joint changes nothing and is ignored, as Pinocchio does).
* **Limits.** A joint's ``<limit lower upper>`` (revolute and prismatic, ``lower < upper``)
  becomes its travel in :attr:`UrdfChain.limits` (``position``; continuous joints have none),
  and ``effort`` (> 0 on every actuated joint) the actuator limits: pass ``limits=chain.limits``
  to :func:`~pjnn_sym.design.make_design`, or your own to override them (``pjnn-sym urdf``
  records them in the manifest). ``velocity`` (> 0, in m/s or rad/s, on any movable joint
  including the passive one; 0 or none: no limit) becomes ``velocity``, present only when some
  joint of the chain has one.
* **Friction.** A joint's ``<dynamics damping friction>`` becomes its link's ``damping``
  (viscous, N·s/m or N·m·s/rad) and ``friction`` (Coulomb, N or N·m): the certificate's plant
  has them (:mod:`pjnn_sym.rig`); a joint without ``<dynamics>`` gets 0, and
  :meth:`UrdfChain.summary` names the joints that have none. ``<calibration>`` is ignored.
* **Names.** Each of our links is named after the URDF joint that moves it, made into a name
  obeying :data:`~pjnn_sym.validate.NAME_RULE` by :func:`make_identifier` (each run of
  characters outside ``[A-Za-z0-9]`` becomes one ``_``, leading and trailing ``_`` go, an empty
  name or a leading digit gets the prefix ``j``, a keyword, C header or reserved file name the
  suffix ``_j``, a long name is cut to 32 characters, and a clash gets the suffix ``_2``,
  ``_3``, ...). The robot name defaults to the URDF robot name made into a name the same way
  (prefix and suffix ``r``). :attr:`UrdfChain.joint_map` and :meth:`UrdfChain.summary` give the
  URDF joint and links behind each of our names.
* **Gravity** is given in the base (root link) frame; the default ``(0, 0, -9.81)`` m/s² is
  that of ROS and Pinocchio.

Every rejection is a :class:`~pjnn_sym.errors.ValidationError` naming the file and the joint or
link concerned.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from lxml import etree

from .errors import ValidationError
from .robot import Link, Robot
from .validate import MAX_NAME_LENGTH, name_problem

if TYPE_CHECKING:
    import yourdfpy

JOINT_TYPES = {"revolute": "revolute", "continuous": "revolute", "prismatic": "prismatic"}
SUPPORTED = "revolute, continuous or prismatic joints (fixed joints are merged)"
DEFAULT_GRAVITY = (0.0, 0.0, -9.81)


@dataclass(frozen=True)
class UrdfChain:
    """A robot imported from a URDF, with the URDF names behind it.

    Attributes
    ----------
    robot : Robot
        The imported robot, passive joint last.
    source : str
        The URDF's path, or ``"URDF text"``.
    urdf_name : str
        The ``<robot name>`` of the URDF.
    urdf_joints : tuple of str
        The URDF joint behind each link of ``robot`` (same order).
    bodies : tuple of tuple of str
        The URDF links merged into each link of ``robot`` (the moving link first, then those
        fixed to it).
    base : tuple of str
        The URDF links of the fixed base (the root first).
    """

    robot: Robot
    source: str
    urdf_name: str
    urdf_joints: tuple[str, ...]
    bodies: tuple[tuple[str, ...], ...]
    base: tuple[str, ...]
    position: tuple = ()  # per link: the URDF's (lower, upper) or None
    effort: tuple | None = None  # per actuated link: the URDF's effort limit, or None
    velocity: tuple = ()  # per link: the URDF's velocity limit (m/s or rad/s) or None
    without_dynamics: tuple = ()  # our names of the links whose URDF joint has no <dynamics>

    @property
    def limits(self) -> dict:
        """The URDF's limits in the form of ``make_design(..., limits=...)`` (``velocity`` only
        when the URDF gives one for some joint of the chain)."""
        limits = {"position": list(self.position) if self.position else None,
                  "effort": None if self.effort is None else list(self.effort)}
        if any(v is not None for v in self.velocity):
            limits["velocity"] = list(self.velocity)
        return limits

    @property
    def joint_map(self) -> dict[str, str]:
        """Our link name -> the URDF joint name."""
        return dict(zip(self.robot.joint_names, self.urdf_joints))

    def summary(self) -> str:
        """One markdown paragraph: the file, and the URDF joint and links behind every link."""
        links = "; ".join(
            f"`{ours}` ← joint `{joint}` moving " + " + ".join(f"`{b}`" for b in body)
            for ours, joint, body in zip(self.robot.joint_names, self.urdf_joints, self.bodies))
        friction = "; ".join(f"`{link.name}` damping {link.damping:g}, friction {link.friction:g}"
                             for link in self.robot.links
                             if link.name not in self.without_dynamics)
        none = ", ".join(f"`{name}`" for name in self.without_dynamics)
        return (f"Imported from `{Path(self.source).name}` (URDF robot `{self.urdf_name}`) by "
                f"`pjnn_sym.urdf`, fixed joints merged: {links}; fixed base "
                + " + ".join(f"`{b}`" for b in self.base) + ". Joint friction from "
                "`<dynamics>`: " + (friction or "none") + (
                    f"; no `<dynamics>` (friction 0 unless the design's envelope gives it): "
                    f"{none}" if none else "") + ".")


def rpy_from_matrix(rotation: object) -> tuple[float, float, float]:
    """Roll, pitch, yaw (rad) with ``R = Rz(yaw) Ry(pitch) Rx(roll)`` for a rotation matrix.

    Yaw is taken from the first column, then roll and pitch from ``Rz(yaw)ᵀ R = Ry(pitch)
    Rx(roll)``, whose entries stay well conditioned at every pitch: at gimbal lock
    (``pitch = ±π/2``) the first column's horizontal part vanishes, yaw becomes arbitrary and
    roll absorbs the rest, so the round trip ``R -> rpy -> R`` is exact to rounding everywhere.

    Parameters
    ----------
    rotation : 3x3 array
        A rotation matrix (orthonormal, determinant +1).

    Returns
    -------
    tuple of float
        ``(roll, pitch, yaw)``; pitch in ``[-π/2, π/2]``.
    """
    r = np.asarray(rotation, dtype=float)
    yaw = float(np.arctan2(r[1, 0], r[0, 0]))
    cy, sy = np.cos(yaw), np.sin(yaw)
    unyawed = np.array([[cy, sy, 0.0], [-sy, cy, 0.0], [0.0, 0.0, 1.0]]) @ r
    pitch = float(np.arctan2(-unyawed[2, 0], unyawed[0, 0]))
    roll = float(np.arctan2(-unyawed[1, 2], unyawed[1, 1]))
    return roll + 0.0, pitch + 0.0, yaw + 0.0  # no negative zeros


def make_identifier(text: str, prefix: str = "j") -> str:
    """``text`` as a name obeying :data:`~pjnn_sym.validate.NAME_RULE`.

    Every run of characters outside ``[A-Za-z0-9]`` becomes one ``_`` and leading and trailing
    ``_`` are dropped; a name then empty or starting with a digit gets ``prefix`` in front
    (``"1"`` -> ``"j1"``, ``""`` -> ``"j"``); it is cut to
    :data:`~pjnn_sym.validate.MAX_NAME_LENGTH` characters; a C or Python keyword, C standard
    header or reserved file name gets ``"_" + prefix`` after it (``"math"`` -> ``"math_j"``).

    Parameters
    ----------
    text : str
        Any name, e.g. a URDF joint name.
    prefix : str
        Letters and digits, starting with a letter, at most 8 characters.

    Returns
    -------
    str
        A name for which :func:`~pjnn_sym.validate.name_problem` is None.
    """
    if not isinstance(prefix, str) or not re.fullmatch(r"[A-Za-z][A-Za-z0-9]{0,7}", prefix):
        raise ValidationError("prefix", f"{prefix!r}", "1 to 8 letters and digits, starting "
                              "with a letter")
    if not isinstance(text, str):
        raise ValidationError("name", f"{text!r} is not a string", "a str")
    name = re.sub(r"[^A-Za-z0-9]+", "_", text).strip("_")
    if not name[:1].isalpha():
        name = prefix + name
    name = name[:MAX_NAME_LENGTH].rstrip("_")
    if name_problem(name) is not None:  # a keyword, header or reserved file name
        name = name[:MAX_NAME_LENGTH - len(prefix) - 1].rstrip("_") + "_" + prefix
    return name


def _unique(names: list[str]) -> list[str]:
    """Suffix ``_2``, ``_3``, ... to repeated names (in order), never taking another's name;
    a suffixed name is cut so that it keeps within :data:`~pjnn_sym.validate.MAX_NAME_LENGTH`
    characters."""
    reserved, used, out = set(names), set(), []
    for name in names:
        candidate, k = name, 1
        while candidate in used or (candidate != name and candidate in reserved):
            k += 1
            suffix = f"_{k}"
            candidate = name[:MAX_NAME_LENGTH - len(suffix)].rstrip("_") + suffix
        used.add(candidate)
        out.append(candidate)
    return out


NO_DTD = "a URDF without DOCTYPE or entity declarations"


def _parser(target: object = None) -> etree.XMLParser:
    """lxml's strict parser: no recovery, no DTD loading, no entity expansion, no network."""
    return etree.XMLParser(recover=False, resolve_entities=False, load_dtd=False,
                           dtd_validation=False, attribute_defaults=False, no_network=True,
                           huge_tree=False, remove_blank_text=True, target=target)


class _DoctypeFinder:
    """A parser target recording the DOCTYPE declaration, if any (it is reported before the
    internal subset is read, so also in a document that fails later)."""

    def __init__(self):
        self.found: tuple | None = None

    def doctype(self, name, public_id, system_url):
        self.found = (name, public_id, system_url)

    def start(self, tag, attrib, nsmap=None):
        pass

    def end(self, tag):
        pass

    def data(self, text):
        pass

    def comment(self, text):
        pass

    def pi(self, target, data=None):
        pass

    def close(self):
        return self.found


def _dtd_problem(source: str, name: object, system_url: object, entities: list[str]) -> str:
    external = f" with the external DTD {system_url!r}" if system_url else ""
    declared = f", declaring the entities {', '.join(entities)}" if entities else ""
    return f"{source!r} declares a DOCTYPE (DTD) for <{name}>{external}{declared}"


def _strict_root(data: bytes, source: str) -> etree._Element:
    """The root element of ``data`` parsed strictly; a DOCTYPE (internal or external DTD), an
    entity declaration or any entity reference but the five predefined ones and character
    references is refused, as is anything not well-formed."""
    valid = "a URDF file (XML with a <robot name=...> root)"
    try:
        root = etree.fromstring(data, _parser())
    except etree.XMLSyntaxError as error:
        finder = _DoctypeFinder()
        try:
            etree.fromstring(data, _parser(finder))
        except etree.XMLSyntaxError:
            pass
        if finder.found is not None:
            name, _, system_url = finder.found
            raise ValidationError("URDF", _dtd_problem(source, name, system_url, []),
                                  NO_DTD) from None
        undeclared = re.match(r"Entity '([^']*)' not defined", error.msg or "")
        if undeclared:
            raise ValidationError("URDF", f"{source!r} uses the entity &{undeclared.group(1)}; "
                                  f"(line {error.lineno})", NO_DTD) from None
        raise ValidationError("URDF", f"{source!r} is not well-formed XML ({error.msg})",
                              valid) from None
    info = root.getroottree().docinfo
    if info.doctype or info.internalDTD is not None or info.externalDTD is not None:
        dtd = info.internalDTD
        entities = [] if dtd is None else [repr(e.name) for e in dtd.iterentities()]
        name = info.root_name if dtd is None else dtd.name
        raise ValidationError("URDF", _dtd_problem(source, name, info.system_url, entities),
                              NO_DTD)
    entity = next(root.iter(etree.Entity), None)
    if entity is not None:
        raise ValidationError("URDF", f"{source!r} uses the entity {entity.text} (line "
                              f"{entity.sourceline})", NO_DTD)
    if root.tag != "robot":
        raise ValidationError("URDF", f"{source!r} has root element <{root.tag}>, not <robot>",
                              valid)
    return root


def _load(data: bytes, source: str) -> yourdfpy.URDF:
    """Parse URDF bytes strictly and hand the tree to yourdfpy, turning every parse failure
    into a ValidationError.

    ``yourdfpy.URDF.load`` parses with lxml's defaults and, when that fails, falls back to a
    recovering parse that silently drops what it cannot read (a truncated file, an entity of an
    unread DTD in a mass, axis or origin); it is therefore not used: yourdfpy only turns the
    strictly parsed tree into its model, as ``URDF.load`` does after parsing.
    """
    import yourdfpy  # imported here: it loads trimesh, which doubles `import pjnn_sym`

    root = _strict_root(data, source)
    _check_numbers(root, source)
    _check_inertials(root, source)
    etree.strip_tags(root, etree.Comment)
    etree.cleanup_namespaces(root)
    try:
        return yourdfpy.URDF(robot=yourdfpy.URDF._parse_robot(xml_element=root),
                             build_scene_graph=False, build_collision_scene_graph=False,
                             load_meshes=False, load_collision_meshes=False)
    # yourdfpy reports missing attributes or elements as whatever Python error they cause
    except Exception as error:
        raise ValidationError(
            "URDF", f"{source!r} could not be parsed by yourdfpy ({type(error).__name__}: "
            f"{error})", "a URDF whose <robot>, <link> and <joint> elements have names and "
            "whose joints have <parent link> and <child link>; numeric attributes") from None


INERTIA_ATTRIBUTES = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")  # a finite decimal, no '_'
VECTOR_ATTRIBUTES = {"origin": ("xyz", "rpy"), "axis": ("xyz",)}
NUMBER_ATTRIBUTES = {"mass": ("value",), "inertia": INERTIA_ATTRIBUTES,
                     "limit": ("lower", "upper", "effort", "velocity"),
                     "dynamics": ("damping", "friction")}


def _check_numbers(root: etree._Element, source: str) -> None:
    """Every number pjnn_sym reads is a finite decimal (``1_000``, ``0x10``, ``nan`` and ``inf``
    are refused, not read in Python's own syntax), every vector has exactly three of them, and
    a ``<limit>`` gives both ``lower`` and ``upper`` or neither (the URDF default 0 of a
    missing one would be a travel nobody wrote)."""
    for element in root.iter():
        if not isinstance(element.tag, str):
            continue
        owner = next((e for e in element.iterancestors() if e.tag in ("joint", "link")), None)
        where = f"{source} line {element.sourceline}" + (
            f" {owner.tag} {owner.get('name')!r}" if owner is not None else "") + f" <{element.tag}>"
        for attribute in VECTOR_ATTRIBUTES.get(element.tag, ()):
            text = element.get(attribute)
            if text is not None and (len(text.split()) != 3 or not all(
                    _NUMBER.fullmatch(v) for v in text.split())):
                raise ValidationError(f"{where} {attribute}", f"{text!r}",
                                      "three finite decimal numbers separated by spaces")
        for attribute in NUMBER_ATTRIBUTES.get(element.tag, ()):
            text = element.get(attribute)
            if text is not None and not _NUMBER.fullmatch(text.strip()):
                raise ValidationError(f"{where} {attribute}", f"{text!r}",
                                      "a finite decimal number")
        if element.tag == "limit" and (element.get("lower") is None) != (
                element.get("upper") is None):
            raise ValidationError(f"{where}", "gives only one of lower and upper",
                                  "both lower and upper (m or rad), or neither")


def _check_inertials(root: etree._Element, source: str) -> None:
    """Every ``<inertial>`` has a numeric ``<mass value>`` and an ``<inertia>`` with all six
    attributes (yourdfpy silently fills a missing ``ixx``/``iyy``/``izz`` with 1 and a missing
    mass with 0; Pinocchio's parser rejects such files too)."""
    for link in root.iter("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        where = f"{source} link {link.get('name')!r}"
        valid = ("an <inertial> with <mass value=\"kg\"/> and <inertia> giving all of "
                 + ", ".join(INERTIA_ATTRIBUTES) + " (kg·m², about the centre of mass)")
        mass = inertial.find("mass")
        try:
            float(mass.get("value"))
        except (AttributeError, TypeError, ValueError):
            raise ValidationError(where, "has an <inertial> without <mass value>", valid) from None
        inertia = inertial.find("inertia")
        if inertia is None:
            raise ValidationError(where, "has an <inertial> without <inertia>", valid)
        missing = [a for a in INERTIA_ATTRIBUTES if inertia.get(a) is None]
        if missing:
            raise ValidationError(where, "has an <inertia> without " + ", ".join(missing), valid)


def _origin(matrix: np.ndarray | None) -> np.ndarray:
    return np.eye(4) if matrix is None else np.asarray(matrix, dtype=float)


@dataclass(frozen=True, eq=False)
class _Body:
    """A rigid body: its URDF links with their poses in the body frame."""

    links: tuple[str, ...]
    poses: tuple[np.ndarray, ...]


@dataclass(frozen=True, eq=False)
class _Movable:
    """A movable joint, the body it hangs on, and its placed frame in that body's frame."""

    body: int
    joint: yourdfpy.Joint
    placement: np.ndarray


def _merged_inertia(model: yourdfpy.URDF, body: _Body, source: str
                    ) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass, centre of mass and inertia about it of ``body``, in the body frame."""
    masses, coms, inertias = [], [], []
    for name, pose in zip(body.links, body.poses):
        inertial = model.link_map[name].inertial
        if inertial is None:
            continue
        # missing mass values and inertia attributes were rejected on the XML (_check_inertials)
        where = f"{source} link {name!r}"
        if inertial.mass is None or inertial.inertia is None:
            missing = "<mass value>" if inertial.mass is None else "<inertia>"
            raise ValidationError(where, f"has an <inertial> without {missing}",
                                  "an <inertial> with <mass value> and <inertia>")
        if not np.isfinite(inertial.mass) or inertial.mass < 0.0:
            raise ValidationError(where, f"has mass {inertial.mass!r} kg", "a mass >= 0 kg")
        frame = pose @ _origin(inertial.origin)
        rotation = frame[:3, :3]
        masses.append(float(inertial.mass))
        coms.append(frame[:3, 3])
        inertias.append(rotation @ np.asarray(inertial.inertia, dtype=float) @ rotation.T)
    mass = float(sum(masses))
    if mass <= 0.0:
        return 0.0, np.zeros(3), np.zeros((3, 3))
    com = sum(m * c for m, c in zip(masses, coms)) / mass
    inertia = np.zeros((3, 3))
    for m, c, tensor in zip(masses, coms, inertias):
        d = c - com
        inertia += tensor + m * (float(d @ d) * np.eye(3) - np.outer(d, d))
    return mass, com, 0.5 * (inertia + inertia.T)


def _tree(model: yourdfpy.URDF, source: str) -> tuple[str, dict[str, list]]:
    """The root link and each link's child joints (URDF order), after the structural checks."""
    links = [link.name for link in model.robot.links]
    for kind, names in (("link", links), ("joint", [j.name for j in model.robot.joints])):
        repeated = sorted({name for name in names if names.count(name) > 1})
        if repeated:
            raise ValidationError(f"{source} {kind} {repeated[0]!r}", "is defined twice",
                                  f"unique {kind} names")
    children: dict[str, list] = {name: [] for name in links}
    parent_joint: dict[str, str] = {}
    for joint in model.robot.joints:
        for role, link in (("parent", joint.parent), ("child", joint.child)):
            if link not in children:
                raise ValidationError(f"{source} joint {joint.name!r}",
                                      f"has {role} link {link!r}, which is not defined",
                                      "links defined by <link> elements")
        if joint.child in parent_joint:
            raise ValidationError(f"{source} joint {joint.name!r}",
                                  f"has child link {joint.child!r}, already the child of joint "
                                  f"{parent_joint[joint.child]!r}",
                                  "a tree (each link the child of at most one joint)")
        parent_joint[joint.child] = joint.name
        children[joint.parent].append(joint)
    roots = [name for name in links if name not in parent_joint]
    if len(roots) != 1:
        raise ValidationError(f"{source}", f"has root links {roots} (links that are no joint's "
                              "child)", "exactly one root link")
    reached, stack = set(), [roots[0]]
    while stack:
        link = stack.pop()
        reached.add(link)
        stack.extend(joint.child for joint in children[link])
    if len(reached) != len(links):
        loose = [name for name in links if name not in reached]
        raise ValidationError(f"{source}", f"links {loose} are not connected to the root "
                              f"{roots[0]!r} (a loop of joints)", "a tree of links")
    for joint in model.robot.joints:
        where = f"{source} joint {joint.name!r}"
        if joint.type != "fixed" and joint.type not in JOINT_TYPES:
            raise ValidationError(where, f"has type {joint.type!r}, which pjnn_sym cannot model",
                                  SUPPORTED)
        # a fixed joint cannot move, so a <mimic> on it changes nothing
        if joint.mimic is not None and joint.type != "fixed":
            raise ValidationError(where, f"mimics joint {joint.mimic.joint!r} (<mimic>), a "
                                  "coupling pjnn_sym cannot model",
                                  f"independent {SUPPORTED}; remove the <mimic> or the joint")
    return roots[0], children


def _bodies(root: str, children: dict[str, list]) -> tuple[list[_Body], list[_Movable]]:
    """Split the tree into rigid bodies (the root's first); return them and the movable
    joints."""
    bodies: list[tuple[list[str], list[np.ndarray]]] = []
    movable: list[_Movable] = []
    stack = [(root, np.eye(4), None)]
    while stack:
        link, pose, body = stack.pop()
        if body is None:
            bodies.append(([], []))
            body = len(bodies) - 1
        bodies[body][0].append(link)
        bodies[body][1].append(pose)
        pending = []
        for joint in children[link]:
            placed = pose @ _origin(joint.origin)
            if joint.type == "fixed":
                pending.append((joint.child, placed, body))
            else:
                movable.append(_Movable(body, joint, placed))
                pending.append((joint.child, np.eye(4), None))
        stack.extend(reversed(pending))  # depth first, in URDF order
    return [_Body(tuple(links), tuple(poses)) for links, poses in bodies], movable


def _serial(bodies: list[_Body], movable: list[_Movable], order: dict[str, int],
            source: str) -> list[_Movable]:
    """The movable joints from the base outwards, rejecting a branching chain (naming the
    first two branches in URDF order)."""
    starts = {b.links[0]: i for i, b in enumerate(bodies)}
    chain, body = [], 0
    while True:
        out = sorted((m for m in movable if m.body == body), key=lambda m: order[m.joint.name])
        if not out:
            return chain
        if len(out) > 1:
            first, second = out[0].joint, out[1].joint
            raise ValidationError(
                f"{source} link {bodies[body].links[0]!r}",
                f"the chain branches here: movable joints {first.name!r} (on link "
                f"{first.parent!r}) and {second.name!r} (on link {second.parent!r}) both hang on "
                "this rigid body", "a serial chain of movable joints (side branches of fixed "
                "joints only are merged)")
        chain.append(out[0])
        body = starts[out[0].joint.child]


def _check_passive(passive: object, chain: list[_Movable], model: yourdfpy.URDF,
                   source: str) -> None:
    names = [m.joint.name for m in chain]
    listed = ", ".join(repr(n) for n in names)
    if len(names) < 2:
        raise ValidationError(f"{source}", f"has {len(names)} movable joint(s) "
                              f"({listed or 'none'})",
                              "at least two movable joints (actuated ones and the passive one)")
    if not isinstance(passive, str) or passive not in names:
        fixed = isinstance(passive, str) and passive in model.joint_map
        raise ValidationError(
            "passive", f"{passive!r} is {'a fixed joint' if fixed else 'not a joint'} of "
            f"{source} (its movable joints, base first: {listed})",
            "the URDF name of the last movable joint")
    after = names[names.index(passive) + 1:]
    if after:
        raise ValidationError(
            "passive", f"{passive!r} is followed by the movable joint(s) "
            + ", ".join(repr(n) for n in after) + f" in {source}",
            f"the last movable joint of the chain ({names[-1]!r}): pjnn_sym needs the passive "
            "joint last")


def _chain(model: yourdfpy.URDF, source: str, passive: str, name: str | None,
           gravity: object) -> UrdfChain:
    root, children = _tree(model, source)
    bodies, movable = _bodies(root, children)
    order = {joint.name: i for i, joint in enumerate(model.robot.joints)}
    chain = _serial(bodies, movable, order, source)
    _check_passive(passive, chain, model, source)
    names = _unique([make_identifier(m.joint.name) for m in chain])
    starts = {b.links[0]: b for b in bodies}
    links, merged, position, efforts, velocity, without = [], [], [], [], [], []
    for ours, mounted in zip(names, chain):
        joint, placement = mounted.joint, mounted.placement
        body = starts[joint.child]
        mass, com, inertia = _merged_inertia(model, body, source)
        where = f"{source} joint {joint.name!r}"
        if mass <= 0.0:
            raise ValidationError(where, f"moves link {joint.child!r}, whose mass (with the "
                                  "links fixed to it) is 0 kg (no <inertial> with a mass)",
                                  f"an <inertial> with mass > 0 on link {joint.child!r} "
                                  "(pjnn_sym needs every moving link to have mass)")
        dynamics = getattr(joint, "dynamics", None)
        if dynamics is None:
            without.append(ours)
        try:
            link = Link(ours, JOINT_TYPES[joint.type], axis=tuple(joint.axis), mass=mass,
                        com=tuple(com), inertia=inertia, origin_xyz=tuple(placement[:3, 3]),
                        origin_rpy=rpy_from_matrix(placement[:3, :3]),
                        actuated=joint.name != passive,
                        damping=float(getattr(dynamics, "damping", None) or 0.0),
                        friction=float(getattr(dynamics, "friction", None) or 0.0))
        except ValidationError as error:
            raise ValidationError(f"{where} (URDF link {joint.child!r}), {error.field}",
                                  error.problem, error.valid) from None
        links.append(link)
        merged.append(body.links)
        position.append(_travel(joint, where))
        velocity.append(_limit(joint, "velocity", where, "m/s or rad/s"))
        efforts.append(_limit(joint, "effort", where, "N or N m") if joint.name != passive
                       else None)
    robot_name = make_identifier(model.robot.name, "r") if name is None else name
    robot = Robot(robot_name, tuple(links), gravity=gravity)
    actuated = efforts[:-1]
    return UrdfChain(robot, source, model.robot.name, tuple(m.joint.name for m in chain),
                     tuple(merged), bodies[0].links, tuple(position),
                     tuple(actuated) if all(e is not None for e in actuated) else None,
                     tuple(velocity), tuple(without))


def _travel(joint, where: str) -> tuple | None:
    """A revolute or prismatic joint's ``<limit lower upper>`` (None for continuous joints and
    where the URDF gives no range)."""
    limit = getattr(joint, "limit", None)
    if joint.type == "continuous" or limit is None:
        return None
    lower, upper = getattr(limit, "lower", None), getattr(limit, "upper", None)
    if lower is None or upper is None or (lower == 0.0 and upper == 0.0):
        return None
    lower, upper = float(lower), float(upper)
    if not (np.isfinite(lower) and np.isfinite(upper) and lower < upper):
        raise ValidationError(f"{where} <limit>", f"lower {lower!r}, upper {upper!r}",
                              "finite lower < upper (m or rad)")
    return (lower, upper)


def _limit(joint, attribute: str, where: str, unit: str) -> float | None:
    """A joint's ``<limit velocity>`` or ``<limit effort>``: None where the URDF gives none or 0
    (unlimited, the URDF default); a negative or non-finite value is refused."""
    limit = getattr(joint, "limit", None)
    value = None if limit is None else getattr(limit, attribute, None)
    if value is None or value == 0.0:
        return None
    value = float(value)
    if not np.isfinite(value) or value < 0.0:
        raise ValidationError(f"{where} <limit>", f"{attribute} {value!r}",
                              f"a finite {attribute} >= 0 ({unit}; 0 or none: no limit)")
    return value


def chain_from_urdf(path: str | Path, passive: str, name: str | None = None,
                    gravity: object = DEFAULT_GRAVITY) -> UrdfChain:
    """Import a URDF file as a robot, keeping the URDF names (see the module docstring).

    Parameters
    ----------
    path : str or Path
        The URDF file.
    passive : str
        URDF name of the passive joint; it must be the last movable joint of the chain.
    name : str, optional
        Robot name (an identifier); default the URDF robot name made into one.
    gravity : 3-vector
        Gravitational acceleration in the root link's frame, m/s².

    Returns
    -------
    UrdfChain

    Raises
    ------
    ValidationError
        The file is missing, not URDF, or not a serial chain pjnn_sym can model.
    """
    file = Path(path)
    if not file.is_file():
        raise ValidationError("URDF", f"{str(file)!r} is not a file", "the path of a URDF file")
    try:
        data = file.read_bytes()
    except OSError as error:
        raise ValidationError("URDF", f"{str(file)!r} cannot be read ({error.strerror})",
                              "a readable URDF file") from None
    return _chain(_load(data, str(file)), str(file), passive, name, gravity)


def chain_from_urdf_string(text: str | bytes, passive: str, name: str | None = None,
                           gravity: object = DEFAULT_GRAVITY) -> UrdfChain:
    """:func:`chain_from_urdf` for URDF text instead of a file."""
    if not isinstance(text, (str, bytes)):
        raise ValidationError("URDF", f"{type(text).__name__} is not URDF text", "str or bytes")
    data = text.encode() if isinstance(text, str) else text
    return _chain(_load(data, "URDF text"), "URDF text", passive, name, gravity)


def robot_from_urdf(path: str | Path, passive: str, name: str | None = None,
                    gravity: object = DEFAULT_GRAVITY) -> Robot:
    """Import a URDF file as a :class:`~pjnn_sym.robot.Robot` (passive joint last).

    Parameters
    ----------
    path : str or Path
        The URDF file.
    passive : str
        URDF name of the passive joint; it must be the last movable joint of the chain.
    name : str, optional
        Robot name (an identifier); default the URDF robot name made into one.
    gravity : 3-vector
        Gravitational acceleration in the root link's frame, m/s² (default ``(0, 0, -9.81)``).

    Returns
    -------
    Robot

    Raises
    ------
    ValidationError
        The file is missing, not URDF, or not a serial chain pjnn_sym can model.

    See Also
    --------
    chain_from_urdf : the same, with the URDF joint and link names.
    """
    return chain_from_urdf(path, passive, name, gravity).robot


def robot_from_urdf_string(text: str | bytes, passive: str, name: str | None = None,
                           gravity: object = DEFAULT_GRAVITY) -> Robot:
    """:func:`robot_from_urdf` for URDF text instead of a file."""
    return chain_from_urdf_string(text, passive, name, gravity).robot


__all__ = ["UrdfChain", "chain_from_urdf", "chain_from_urdf_string", "robot_from_urdf",
           "robot_from_urdf_string", "rpy_from_matrix", "make_identifier"]
