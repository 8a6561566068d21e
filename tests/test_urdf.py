"""URDF import (pjnn_sym.urdf): M, C q̇ and g against Pinocchio, the conventions, every
rejection, and the ``pjnn-sym urdf`` command."""

from __future__ import annotations

import re
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT, relative_error
from pjnn_sym import ValidationError, make_design, robot_from_urdf
from pjnn_sym.cli import main
from pjnn_sym.dynamics import derive, rpy_matrix
from pjnn_sym.urdf import (chain_from_urdf, chain_from_urdf_string, make_identifier,
                           rpy_from_matrix)
from pjnn_sym.validate import MAX_NAME_LENGTH, name_problem

DATA = ROOT / "tests" / "data" / "urdf"
ARM4, GANTRY3 = DATA / "arm4.urdf", DATA / "gantry3.urdf"
RAIL_ARM = Path(__file__).resolve().parent.parent / "designs" / "urdf" / "rail_arm.urdf"
TOL = 1e-10
STATES = 50
OTHER_GRAVITY = (1.5, -2.0, -9.0)

# URDFs shipped by example-robot-data that are serial chains, with the joint made passive
SHIPPED = (
    ("ur_description/urdf/ur5_robot.urdf", "wrist_3_joint"),
    ("ur_description/urdf/ur10_robot.urdf", "wrist_3_joint"),
    ("double_pendulum_description/urdf/double_pendulum.urdf", "joint2"),
    ("double_pendulum_description/urdf/double_pendulum_continuous.urdf", "joint2"),
    ("double_pendulum_description/urdf/double_pendulum_simple.urdf", "joint2"),
    ("asr_twodof_description/urdf/TwoDofs.urdf", "J2"),
    ("finger_edu_description/robots/finger_edu.urdf", "finger_middle_to_lower_joint"),
    ("kinova_description/robots/kinova.urdf", "j2s6s200_joint_6"),
    ("xarm_description/urdf/xarm7.urdf", "joint7"),
    ("z1_description/urdf/z1.urdf", "jointGripper"),
    ("so_arm_description/urdf/so100.urdf", "gripper"),
    ("talos_data/robots/talos_left_arm.urdf", "gripper_left_joint"),
)


def _robots_folder() -> Path:
    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        pytest.skip("example-robot-data is not installed (pip install -e '.[test]')")
    return Path(dist.locate_file("cmeel.prefix/share/example-robot-data/robots"))


# ---- the cross-check against Pinocchio ----

@pytest.fixture(scope="module")
def derived():
    """Chains and their dynamics, derived once per (URDF, passive joint, gravity)."""
    cache = {}

    def get(path, passive, gravity=None):
        key = (str(path), passive, gravity)
        if key not in cache:
            chain = (chain_from_urdf(path, passive) if gravity is None else
                     chain_from_urdf(path, passive, gravity=gravity))
            cache[key] = chain, derive(chain.robot)
        return cache[key]
    return get


def _pinocchio_q(model, q):
    """Pinocchio's configuration for our joint angles: continuous joints are (cos, sin)."""
    config = np.zeros(model.nq)
    for joint in model.joints[1:]:
        value = q[joint.idx_v]
        config[joint.idx_q:joint.idx_q + joint.nq] = (
            [np.cos(value), np.sin(value)] if joint.nq == 2 else [value])
    return config


def _cross_check(path, chain, dynamics, gravity, label):
    pin = pytest.importorskip("pinocchio")
    model = pin.buildModelFromUrdf(str(path))
    if gravity is not None:
        model.gravity.linear = np.array(gravity, dtype=float)
    data = model.createData()
    assert list(model.names)[1:] == list(chain.urdf_joints)
    assert model.nv == chain.robot.n
    fM, fC, fg = dynamics.function("M"), dynamics.function("C"), dynamics.function("g")
    rng = np.random.default_rng(6)
    span = np.array([np.pi if link.is_revolute else 1.0 for link in chain.robot.links])
    ours = {"M": [], "C dq": [], "g": []}
    theirs = {"M": [], "C dq": [], "g": []}
    for _ in range(STATES):
        q = rng.uniform(-1.0, 1.0, chain.robot.n) * span
        dq = rng.uniform(-2.0, 2.0, chain.robot.n)
        config = _pinocchio_q(model, q)
        mass = np.triu(pin.crba(model, data, config))
        gravity_torque = pin.computeGeneralizedGravity(model, data, config).copy()
        coriolis = pin.nonLinearEffects(model, data, config, dq) - gravity_torque
        theirs["M"].append(mass + np.triu(mass, 1).T)
        theirs["C dq"].append(coriolis)
        theirs["g"].append(gravity_torque)
        ours["M"].append(np.array(fM(q)))
        ours["C dq"].append(np.array(fC(q, dq)) @ dq)
        ours["g"].append(np.array(fg(q)).ravel())
    errors = {key: relative_error(np.array(ours[key]), np.array(theirs[key])) for key in ours}
    print(f"\n{label}: worst relative error vs Pinocchio over {STATES} states: "
          + ", ".join(f"{key} {value:.2e}" for key, value in errors.items()))
    for key, value in errors.items():
        assert value <= TOL, (label, key, value)


@pytest.mark.parametrize("gravity", [None, OTHER_GRAVITY], ids=["default_gravity", "gravity"])
@pytest.mark.parametrize("path, passive", [(ARM4, "wrist-roll"), (GANTRY3, "swing"),
                                           (RAIL_ARM, "pole")],
                         ids=["arm4", "gantry3", "rail_arm (the shipped design)"])
def test_hand_written_urdfs_match_pinocchio(derived, path, passive, gravity):
    chain, dynamics = derived(path, passive, gravity)
    _cross_check(path, chain, dynamics, gravity, f"{path.name} (gravity {gravity or 'default'})")


@pytest.mark.parametrize("gravity", [None, OTHER_GRAVITY], ids=["default_gravity", "gravity"])
@pytest.mark.parametrize("relative, passive", SHIPPED, ids=[Path(r).stem for r, _ in SHIPPED])
def test_example_robot_data_urdfs_match_pinocchio(derived, relative, passive, gravity):
    path = _robots_folder() / relative
    chain, dynamics = derived(path, passive, gravity)
    _cross_check(path, chain, dynamics, gravity, f"{path.name} (gravity {gravity or 'default'})")


# ---- the conventions ----

def test_arm4_chain_names_bodies_and_joint_types(derived):
    chain, _ = derived(ARM4, "wrist-roll")
    robot = chain.robot
    assert robot.name == "Arm_Four_1" and chain.urdf_name == "Arm Four-1"
    assert chain.joint_map == {"j1st_yaw": "1st-yaw", "slide_2": "slide.2", "lambda_j": "lambda",
                               "wrist_roll": "wrist-roll"}
    assert [link.joint for link in robot.links] == ["revolute", "prismatic", "revolute",
                                                    "revolute"]
    assert [link.actuated for link in robot.links] == [True, True, True, False]
    assert chain.base == ("world", "pedestal", "base_sensor")
    assert chain.bodies == (("link1",), ("link2", "camera_link", "camera_optical", "link2b"),
                            ("link3",), ("link4", "tool", "tcp"))
    assert robot.gravity == (0.0, 0.0, -9.81)
    assert robot.links[1].mass == pytest.approx(1.7 + 0.25 + 0.6, abs=1e-15)
    assert robot.links[3].mass == pytest.approx(0.4 + 0.3, abs=1e-15)
    axis = np.array([0.1, 0.2, 2.0])
    assert np.allclose(robot.links[0].axis, axis / np.linalg.norm(axis), atol=1e-15)
    # the first joint's placement composes the base's fixed joint with its own <origin>
    placed = np.eye(4)
    placed[:3, :3], placed[:3, 3] = rpy_matrix((0.02, -0.03, 0.4)), (0.1, -0.05, 0.02)
    own = np.eye(4)
    own[:3, :3], own[:3, 3] = rpy_matrix((0.3, -0.2, 0.5)), (0.05, -0.02, 0.3)
    expected = placed @ own
    assert np.allclose(robot.links[0].origin_xyz, expected[:3, 3], atol=1e-15)
    assert np.allclose(rpy_matrix(robot.links[0].origin_rpy), expected[:3, :3], atol=1e-15)
    assert robot_from_urdf(ARM4, "wrist-roll") == robot


def test_gantry3_urdf_defaults_and_continuous_passive(derived):
    chain, _ = derived(GANTRY3, "swing")
    x, _, swing = chain.robot.links
    assert x.joint == "prismatic" and x.axis == (1.0, 0.0, 0.0)  # no <axis>: (1, 0, 0)
    # no <origin>: the placement is the base's fixed joint alone
    assert x.origin_xyz == pytest.approx((0.0, 0.0, 1.5), abs=1e-15)
    assert x.origin_rpy == pytest.approx((0.0, 0.0, 0.2), abs=1e-15)
    assert swing.joint == "revolute" and not swing.actuated
    assert chain.bodies[-1] == ("pendulum", "bob")


def test_name_and_gravity_arguments():
    chain = chain_from_urdf(GANTRY3, "swing", name="crane", gravity=OTHER_GRAVITY)
    assert chain.robot.name == "crane" and chain.robot.gravity == OTHER_GRAVITY
    with pytest.raises(ValidationError) as info:
        chain_from_urdf(GANTRY3, "swing", name="no good")
    assert info.value.field == "robot.name"
    text = GANTRY3.read_text()
    assert chain_from_urdf_string(text, "swing").robot == chain_from_urdf(GANTRY3, "swing").robot
    assert chain_from_urdf_string(text, "swing").source == "URDF text"


def test_identifiers_are_valid_and_unique():
    assert make_identifier("wrist-roll") == "wrist_roll"
    assert make_identifier("2nd joint") == "j2nd_joint"
    assert make_identifier("class") == "class_j"
    assert make_identifier("") == "j"
    assert make_identifier("7", "r") == "r7"
    text = _chain(_joint("a-b", "revolute", "base", "l1"), _link("l1"),
                  _joint("a.b", "revolute", "l1", "l2"), _link("l2"),
                  _joint("a_b_2", "revolute", "l2", "l3"), _link("l3"))
    robot = chain_from_urdf_string(text, "a_b_2").robot
    assert robot.joint_names == ("a_b", "a_b_3", "a_b_2")


# URDF names meant to break the mapping: empty, digits, '_' runs, separators, keywords, C
# headers, Windows device names, long names, clashes and non-ASCII; in chains of at most 12
# joints (robot.MAX_JOINTS), the names that clash in the same chain
HOSTILE_NAMES = (
    ("", "ä", "j", "-_-", "a__b", "a-b", "a b", "a_b", "a.b", "a_b_2", "1", "j1"),
    ("_a_", "math", "math_j", "String", "int", "class", "con", "COM1", "x" * 60, "x" * 61,
     "9" * 40, "lambda"),
    ("_Bool", "stdio.h", "Ünïcödé joint"),
)
# the first of a clash keeps the name, the others get the next suffix no one else has
HOSTILE_MAPPED = (
    ("j", "j_2", "j_3", "j_4", "a_b", "a_b_3", "a_b_4", "a_b_5", "a_b_6", "a_b_2", "j1", "j1_2"),
    ("a", "math_j", "math_j_2", "String_j", "int_j", "class_j", "con_j", "COM1_j", "x" * 32,
     "x" * 30 + "_2", "j" + "9" * 31, "lambda_j"),
    ("Bool", "stdio_h", "n_c_d_joint"),
)


@pytest.mark.parametrize("text, expected", [
    ("", "j"), ("1", "j1"), ("_a_", "a"), ("a__b", "a_b"), ("a-b", "a_b"), ("a b", "a_b"),
    ("a.b", "a_b"), ("-_-", "j"), ("math", "math_j"), ("String", "String_j"), ("int", "int_j"),
    ("class", "class_j"), ("con", "con_j"), ("COM1", "COM1_j"), ("_Bool", "Bool"),
    ("stdio.h", "stdio_h"), ("ä", "j"), ("aäb", "a_b"), ("x" * 60, "x" * MAX_NAME_LENGTH),
    ("9" * 40, "j" + "9" * (MAX_NAME_LENGTH - 1)), ("a" * 31 + "_b", "a" * 31),
])
def test_make_identifier_obeys_the_name_rule(text, expected):
    assert make_identifier(text) == expected
    assert name_problem(expected) is None


def test_make_identifier_obeys_the_name_rule_on_random_text():
    rng = np.random.default_rng(3)
    alphabet = list("aZ09_-. /äß") + ["math", "int", "con", "class", "_", "__", "lpt9"]
    for _ in range(3000):
        text = "".join(rng.choice(alphabet, size=int(rng.integers(0, 14))))
        for prefix in ("j", "r"):
            name = make_identifier(text, prefix)
            assert name_problem(name) is None, (text, name, name_problem(name))


@pytest.mark.parametrize("prefix", ["", "j_", "1", "_j", "prefix_too_long", 7])
def test_make_identifier_rejects_a_bad_prefix(prefix):
    with pytest.raises(ValidationError) as info:
        make_identifier("a", prefix)
    assert info.value.field == "prefix" and repr(prefix) in info.value.problem


@pytest.mark.parametrize("names, expected", list(zip(HOSTILE_NAMES, HOSTILE_MAPPED)),
                         ids=["clashes", "keywords_and_lengths", "others"])
def test_hostile_urdf_names_map_to_unique_names_obeying_the_rule(names, expected):
    """A chain whose joints (and links) carry hostile names imports; each of our names obeys
    the rule, they are distinct, and the map back to the URDF names is kept."""
    elements, parent = [], "base"
    for name in names:
        elements += [_joint(name, "revolute", parent, name or "empty"), _link(name or "empty")]
        parent = name or "empty"
    chain = chain_from_urdf_string(_chain(*elements), names[-1])
    ours = chain.robot.joint_names
    assert ours == expected
    assert [name_problem(name) for name in ours] == [None] * len(names)
    assert len(set(ours)) == len(ours)
    assert list(chain.joint_map.items()) == list(zip(ours, names))
    assert chain.urdf_joints == names
    for ours_name, urdf_name in zip(ours, names):
        assert f"`{ours_name}` ← joint `{urdf_name}` moving" in chain.summary()


@pytest.mark.parametrize("urdf_name, ours", [("math", "math_r"), ("1", "r1"), ("", "r"),
                                             ("my robot", "my_robot")])
def test_robot_name_from_the_urdf_obeys_the_name_rule(urdf_name, ours):
    text = _two_links_then().replace('<robot name="test">', f'<robot name="{urdf_name}">')
    chain = chain_from_urdf_string(text, "j2")
    assert chain.robot.name == ours and chain.urdf_name == urdf_name


@pytest.mark.parametrize("pitch", [np.pi / 2, -np.pi / 2])
def test_rpy_extraction_round_trips_at_random_and_gimbal_lock_rotations(pitch):
    rng = np.random.default_rng(12)
    rotations = []
    for _ in range(300):
        Q, R = np.linalg.qr(rng.normal(size=(3, 3)))
        Q = Q @ np.diag(np.sign(np.diag(R)))
        rotations.append(Q * np.sign(np.linalg.det(Q)))
    for offset in (0.0, 1e-15, -1e-12, 1e-9, -1e-7, 1e-5):
        for _ in range(20):
            roll, yaw = rng.uniform(-np.pi, np.pi, 2)
            rotations.append(rpy_matrix((roll, pitch + offset, yaw)))
    rotations += [np.eye(3), np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]),
                  np.diag([-1.0, -1.0, 1.0])]
    worst = 0.0
    for rotation in rotations:
        roll, pitch_out, yaw = rpy_from_matrix(rotation)
        assert -np.pi / 2 <= pitch_out <= np.pi / 2
        worst = max(worst, float(np.max(np.abs(rpy_matrix((roll, pitch_out, yaw)) - rotation))))
    print(f"\nrpy round trip (pitch near {pitch:+.4f}): worst |R - R(rpy(R))| = {worst:.2e}")
    assert worst <= 1e-12


# ---- rejections ----

INERTIAL = ('<inertial><origin xyz="0.1 0.02 0"/><mass value="1.0"/><inertia ixx="0.01" '
            'ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>')


def _link(name, inertial=True):
    return f'<link name="{name}">{INERTIAL if inertial else ""}</link>'


def _joint(name, kind, parent, child, extra=""):
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="0.2 0 0" rpy="0.1 0.2 0.3"/>'
            f'<axis xyz="0 1 1"/>{extra}</joint>')


def _chain(*elements):
    return '<robot name="test"><link name="base"/>' + "".join(elements) + "</robot>"


def _rejected(text, passive, field):
    with pytest.raises(ValidationError) as info:
        chain_from_urdf_string(text, passive)
    assert info.value.field == field, str(info.value)
    return str(info.value)


def _two_links_then(*elements):
    return _chain(_joint("j1", "revolute", "base", "l1"), _link("l1"),
                  _joint("j2", "revolute", "l1", "l2"), _link("l2"), *elements)


@pytest.mark.parametrize("kind", ["floating", "planar"])
def test_floating_and_planar_joints_are_rejected(kind):
    text = _two_links_then(_joint("j3", kind, "l2", "l3"), _link("l3"))
    message = _rejected(text, "j3", "URDF text joint 'j3'")
    assert f"has type {kind!r}, which pjnn_sym cannot model" in message
    assert "revolute, continuous or prismatic joints (fixed joints are merged)" in message


def test_mimic_joint_is_rejected():
    text = _two_links_then(_joint("j3", "revolute", "l2", "l3", '<mimic joint="j2"/>'),
                           _link("l3"))
    message = _rejected(text, "j3", "URDF text joint 'j3'")
    assert "mimics joint 'j2' (<mimic>)" in message and "remove the <mimic>" in message


def test_panda_is_rejected_for_its_mimic_finger_and_then_for_its_branching_hand():
    path = _robots_folder() / "panda_description/urdf/panda.urdf"
    with pytest.raises(ValidationError) as info:
        chain_from_urdf(path, "panda_joint7")
    assert info.value.field == f"{path} joint 'panda_finger_joint2'"
    assert "mimics joint 'panda_finger_joint1'" in str(info.value)
    unmimicked = re.sub(r"<mimic[^>]*/>", "", path.read_text())
    message = _rejected(unmimicked, "panda_joint7", "URDF text link 'panda_link7'")
    assert ("movable joints 'panda_finger_joint1' (on link 'panda_hand') and "
            "'panda_finger_joint2' (on link 'panda_hand')") in message


def test_branch_of_two_movable_joints_on_one_rigid_body_is_rejected():
    text = _chain(_joint("j1", "revolute", "base", "l1"), _link("l1"),
                  _joint("bracket", "fixed", "l1", "l1b"), _link("l1b"),
                  _joint("j2", "revolute", "l1b", "l2"), _link("l2"),
                  _joint("j3", "revolute", "l1", "l3"), _link("l3"))
    message = _rejected(text, "j2", "URDF text link 'l1'")
    assert "the chain branches here: movable joints 'j2' (on link 'l1b') and 'j3' (on link " \
           "'l1')" in message
    assert "side branches of fixed joints only are merged" in message


def test_fixed_side_branch_is_merged_not_rejected():
    text = _two_links_then(_joint("sensor_mount", "fixed", "l1", "sensor"), _link("sensor"))
    chain = chain_from_urdf_string(text, "j2")
    assert chain.bodies == (("l1", "sensor"), ("l2",))
    assert chain.robot.links[0].mass == 2.0


@pytest.mark.parametrize("elements, field, problem", [
    ((_joint("j3", "revolute", "l2", "l9"),), "URDF text joint 'j3'",
     "has child link 'l9', which is not defined"),
    ((_link("other"),), "URDF text", "has root links ['base', 'other']"),
    ((_joint("j3", "revolute", "l1", "l2"),), "URDF text joint 'j3'",
     "has child link 'l2', already the child of joint 'j2'"),
    ((_joint("j2", "revolute", "l2", "l3"), _link("l3")), "URDF text joint 'j2'",
     "is defined twice"),
    ((_joint("j3", "revolute", "l2", "l3"), '<link name="l3"><inertial><mass value="1"/>'
      "</inertial></link>"), "URDF text link 'l3'", "has an <inertial> without <inertia>"),
    ((_joint("j3", "revolute", "l2", "l3"), '<link name="l3"><inertial><mass value="1"/>'
      '<inertia ixx="0.6" iyy="0.6"/></inertial></link>'), "URDF text link 'l3'",
     "has an <inertia> without ixy, ixz, iyz, izz"),
    ((_joint("j3", "revolute", "l2", "l3"), '<link name="l3"><inertial><mass/><inertia '
      'ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>'),
     "URDF text link 'l3'", "has an <inertial> without <mass value>"),
])
def test_malformed_trees_and_inertials_are_rejected(elements, field, problem):
    assert problem in _rejected(_two_links_then(*elements), "j3", field)


def test_passive_joint_not_last_is_rejected():
    with pytest.raises(ValidationError) as info:
        chain_from_urdf(ARM4, "lambda")
    assert info.value.field == "passive"
    assert "'lambda' is followed by the movable joint(s) 'wrist-roll'" in str(info.value)
    assert "the last movable joint of the chain ('wrist-roll')" in str(info.value)


@pytest.mark.parametrize("passive, what", [("elbow", "not a joint"),
                                           ("tool_joint", "a fixed joint")])
def test_unknown_or_fixed_passive_joint_is_rejected(passive, what):
    with pytest.raises(ValidationError) as info:
        chain_from_urdf(ARM4, passive)
    assert info.value.field == "passive"
    assert (f"{passive!r} is {what} of {ARM4} (its movable joints, base first: '1st-yaw', "
            "'slide.2', 'lambda', 'wrist-roll')") in str(info.value)


def test_massless_moving_link_is_rejected_unless_a_fixed_link_gives_it_mass():
    text = _chain(_joint("j1", "revolute", "base", "l1"), _link("l1"),
                  _joint("j2", "revolute", "l1", "l2"), _link("l2", inertial=False))
    message = _rejected(text, "j2", "URDF text joint 'j2'")
    assert "moves link 'l2', whose mass (with the links fixed to it) is 0 kg" in message
    assert "an <inertial> with mass > 0 on link 'l2'" in message
    weighted = text.replace("</robot>", _joint("tip", "fixed", "l2", "weight")
                            + _link("weight") + "</robot>")
    assert chain_from_urdf_string(weighted, "j2").robot.links[1].mass == 1.0


def test_zero_axis_is_rejected_naming_the_joint():
    text = _two_links_then().replace('<axis xyz="0 1 1"/></joint><link name="l2">',
                                     '<axis xyz="0 0 0"/></joint><link name="l2">')
    message = _rejected(text, "j2", "URDF text joint 'j2' (URDF link 'l2'), link (j2).axis")
    assert "has zero length" in message


def test_single_movable_joint_is_rejected():
    text = _chain(_joint("j1", "revolute", "base", "l1"), _link("l1"))
    assert "has 1 movable joint(s) ('j1')" in _rejected(text, "j1", "URDF text")


def test_missing_file_is_rejected(tmp_path):
    path = tmp_path / "absent.urdf"
    with pytest.raises(ValidationError) as info:
        robot_from_urdf(path, "j2")
    assert info.value.field == "URDF" and f"{str(path)!r} is not a file" in str(info.value)


def test_malformed_xml_is_rejected_naming_the_path():
    path = DATA / "malformed.urdf"
    with pytest.raises(ValidationError) as info:
        robot_from_urdf(path, "j1")
    assert info.value.field == "URDF"
    assert (f"{str(path)!r} is not well-formed XML (Premature end of data in tag inertial line "
            "10, line 12, column 1)") in str(info.value)


@pytest.mark.parametrize("text, problem", [
    ("<html><body/></html>", "has root element <html>, not <robot>"),
    ("<robot/>", "could not be parsed by yourdfpy (KeyError: 'name')"),
    ('<robot name="r"><link name="a"/><joint name="j" type="revolute"><child link="a"/>'
     "</joint></robot>", "could not be parsed by yourdfpy (AttributeError"),
])
def test_text_that_is_not_urdf_is_rejected(text, problem):
    assert problem in _rejected(text, "j", "URDF")


# ---- DTDs and entities: refused, never read with another value ----

NO_DTD = "a URDF without DOCTYPE or entity declarations"
LAUGHS = ('<!DOCTYPE robot [<!ENTITY l0 "lol">' + "".join(
    f'<!ENTITY l{i} "' + f"&l{i - 1};" * 10 + '">' for i in range(1, 10)) + "]>")


def _with_entity(where, prolog=""):
    """The two-link chain with ``&m;`` in its first link's mass, its first joint's axis or its
    first joint's origin, after ``prolog``."""
    text = _two_links_then()
    if where == "mass":
        text = text.replace('<mass value="1.0"/>', '<mass value="1&m;"/>', 1)
    elif where == "axis":
        text = text.replace('<axis xyz="0 1 1"/>', '<axis xyz="0 &m; 1"/>', 1)
    elif where == "origin":
        text = text.replace('<origin xyz="0.2 0 0"', '<origin xyz="0.2 &m; 0"', 1)
    else:
        text = text.replace("<link name=\"l1\">", "<link name=\"l1\">&m;", 1)
    assert "&m;" in text
    return prolog + text


@pytest.fixture
def no_recovering_parse(monkeypatch):
    """yourdfpy.URDF.load falls back to lxml's recover mode; fail the test if it is reached."""
    import yourdfpy

    def load(*args, **kwargs):
        raise AssertionError("yourdfpy.URDF.load (and its recovering parse) was called")
    monkeypatch.setattr(yourdfpy.URDF, "load", staticmethod(load))


@pytest.mark.parametrize("where", ["mass", "axis", "origin", "text"])
def test_entity_of_an_external_dtd_is_refused_not_dropped(no_recovering_parse, where):
    text = _with_entity(where, '<!DOCTYPE robot SYSTEM "x.dtd">')
    message = _rejected(text, "j2", "URDF")
    assert ("URDF: 'URDF text' declares a DOCTYPE (DTD) for <robot> with the external DTD "
            f"'x.dtd'; expected {NO_DTD}") == message


@pytest.mark.parametrize("where", ["mass", "axis", "origin", "text"])
def test_undeclared_entity_is_refused_naming_it(no_recovering_parse, where):
    message = _rejected(_with_entity(where), "j2", "URDF")
    assert "'URDF text' uses the entity &m; (line 1)" in message and message.endswith(NO_DTD)


@pytest.mark.parametrize("prolog, problem", [
    ('<!DOCTYPE robot [<!ENTITY m "5">]>', "declares a DOCTYPE (DTD) for <robot>, declaring "
     "the entities 'm'"),
    ('<?xml version="1.0"?>\n<!-- a comment -->\n<!DOCTYPE robot [<!ENTITY m "5">]>',
     "declares a DOCTYPE (DTD) for <robot>, declaring the entities 'm'"),
    ('<!DOCTYPE robot PUBLIC "-//x//y" "http://example.com/x.dtd">',
     "declares a DOCTYPE (DTD) for <robot> with the external DTD 'http://example.com/x.dtd'"),
    ('<!DOCTYPE robot [<!ENTITY % p SYSTEM "http://example.com/p.dtd"> %p;]>',
     "declares a DOCTYPE (DTD) for <robot>"),
    ('<!DOCTYPE robot [<!ENTITY m SYSTEM "file:///etc/hostname">]>',
     "declares a DOCTYPE (DTD) for <robot>"),
    (LAUGHS.replace("]>", '<!ENTITY m "&l9;">]>'), "declares a DOCTYPE (DTD) for <robot>"),
    ("<!DOCTYPE robot [<!ENTITY m >]>", "declares a DOCTYPE (DTD) for <robot>"),
])
@pytest.mark.parametrize("where", ["mass", "text"])
def test_internal_dtd_entities_xxe_and_billion_laughs_are_refused(no_recovering_parse, prolog,
                                                                  problem, where):
    message = _rejected(_with_entity(where, prolog), "j2", "URDF")
    assert f"'URDF text' {problem}" in message and message.endswith(NO_DTD)


def test_doctype_without_entities_is_refused_in_a_file(tmp_path, no_recovering_parse):
    path = tmp_path / "dtd.urdf"
    path.write_text("<!DOCTYPE robot>\n" + _two_links_then())
    with pytest.raises(ValidationError) as info:
        chain_from_urdf(path, "j2")
    assert info.value.field == "URDF" and info.value.valid == NO_DTD
    assert info.value.problem == f"{str(path)!r} declares a DOCTYPE (DTD) for <robot>"
    assert chain_from_urdf_string(_two_links_then(), "j2").robot.links[0].mass == 1.0


def test_predefined_entities_and_character_references_are_read(no_recovering_parse):
    text = _two_links_then().replace('<robot name="test">',
                                     '<robot name="a&amp;b&lt;&gt;&quot;&apos;&#45;&#x43;">')
    text = text.replace('<mass value="1.0"/>', '<mass value="&#50;.5"/>', 1)
    chain = chain_from_urdf_string(text, "j2")
    assert chain.urdf_name == "a&b<>\"'-C" and chain.robot.name == "a_b_C"
    assert chain.robot.links[0].mass == 2.5


def test_truncated_urdf_is_refused_not_recovered(no_recovering_parse):
    text = _two_links_then()
    message = _rejected(text[:text.index("<link name=\"l2\">") + 30], "j2", "URDF")
    assert "'URDF text' is not well-formed XML (" in message


# ---- velocity limits ----

def test_velocity_limits_are_read_for_every_joint_including_the_passive_one(derived):
    chain, _ = derived(ARM4, "wrist-roll")
    assert chain.velocity == (2.0, 1.0, None, 5.0)
    assert chain.limits["velocity"] == [2.0, 1.0, None, 5.0]
    rail = chain_from_urdf(RAIL_ARM, "pole")
    assert rail.limits["velocity"] == [5.0, 4.0, 4.0, None]
    text = _chain(_joint("j1", "revolute", "base", "l1",
                         '<limit lower="-1" upper="1" effort="3" velocity="0"/>'), _link("l1"),
                  _joint("j2", "continuous", "l1", "l2", '<limit effort="0" velocity="7.5"/>'),
                  _link("l2"))
    passive_only = chain_from_urdf_string(text, "j2")
    assert passive_only.velocity == (None, 7.5)
    assert passive_only.limits == {"position": [(-1.0, 1.0), None], "effort": [3.0],
                                   "velocity": [None, 7.5]}
    zero = chain_from_urdf_string(text.replace('velocity="7.5"', 'velocity="0"'), "j2")
    assert zero.velocity == (None, None) and "velocity" not in zero.limits


@pytest.mark.parametrize("value", ["-2", "nan", "inf", "-inf"])
def test_negative_or_non_finite_velocity_limit_is_rejected_naming_the_joint(value):
    text = _chain(_joint("j1", "revolute", "base", "l1",
                         '<limit lower="-1" upper="1" effort="3" velocity="1"/>'), _link("l1"),
                  _joint("j2", "revolute", "l1", "l2",
                         f'<limit lower="-1" upper="1" effort="3" velocity="{value}"/>'),
                  _link("l2"))
    if value == "-2":
        message = _rejected(text, "j2", "URDF text joint 'j2' <limit>")
        assert f"velocity {float(value)!r}" in message
        assert "a finite velocity >= 0 (m/s or rad/s; 0 or none: no limit)" in message
    else:  # not a finite decimal: refused on the XML, before anything reads it
        message = _rejected(text, "j2", "URDF text line 1 joint 'j2' <limit> velocity")
        assert f"{value!r}; expected a finite decimal number" in message


@pytest.mark.parametrize("attribute, value", [
    ('origin xyz', "0 0 0.5 7"), ('origin rpy', "0 0 0 0"), ('origin rpy', "1"),
    ('axis xyz', "1 0"), ('axis xyz', "1 0 nan"), ('limit lower', "0x10"),
    ('limit upper', "1_000"), ('limit effort', "inf")])
def test_vectors_and_numbers_are_read_exactly_as_written_or_refused(attribute, value):
    """Three numbers per vector, finite decimals only: nothing is cut, padded or read in
    Python's own number syntax."""
    tag, name = attribute.split()
    attributes = {"origin": 'xyz="0 0 0.1" rpy="0 0 0"', "axis": 'xyz="0 1 0"',
                  "limit": 'lower="-1" upper="1" effort="3" velocity="1"'}
    attributes[tag] = re.sub(rf'{name}="[^"]*"', f'{name}="{value}"', attributes[tag])
    body = "".join(f"<{t} {a}/>" for t, a in attributes.items())
    text = _chain(_joint("j1", "revolute", "base", "l1", '<limit lower="-1" upper="1" '
                         'effort="3" velocity="1"/>'), _link("l1"),
                  _joint("j2", "revolute", "l1", "l2", body), _link("l2"))
    with pytest.raises(ValidationError, match=rf"<{tag}> {name}: '{re.escape(value)}'"):
        chain_from_urdf_string(text, "j2")


def test_negative_effort_is_refused_not_dropped():
    """A negative effort once dropped every actuator limit silently; it is refused, naming the
    joint."""
    text = _chain(_joint("j1", "revolute", "base", "l1", '<limit lower="-1" upper="1" '
                         'effort="-3" velocity="1"/>'), _link("l1"),
                  _joint("j2", "revolute", "l1", "l2"), _link("l2"))
    with pytest.raises(ValidationError, match=r"joint 'j1' <limit>: effort -3\.0"):
        chain_from_urdf_string(text, "j2")


def test_a_limit_with_one_bound_is_refused():
    text = _chain(_joint("j1", "revolute", "base", "l1", '<limit lower="0.5" effort="3" '
                         'velocity="1"/>'), _link("l1"),
                  _joint("j2", "revolute", "l1", "l2"), _link("l2"))
    with pytest.raises(ValidationError, match="gives only one of lower and upper"):
        chain_from_urdf_string(text, "j2")


# ---- the command ----

def test_urdf_command_writes_the_generated_folder(tmp_path):
    out = tmp_path / "urdf_test"
    assert main(["urdf", str(GANTRY3), "--passive", "swing", "--name", "urdf_test",
                 "--out", str(out), "--quiet"]) == 0
    assert (out / "manifest.json").is_file()
    source = (out / "urdf_test.c").read_text()
    for function in ("mass_matrix", "coriolis", "gravity", "forward_dynamics"):
        assert f"int urdf_test_{function}(" in source, function


@pytest.mark.parametrize("arguments, message", [
    (["--passive", "bob_joint"], "pjnn-sym: error: passive: 'bob_joint' is a fixed joint of"),
    (["--passive", "swing", "--gravity", "0,-9.81"],
     "pjnn-sym: error: --gravity: '0,-9.81' has 2 field(s)"),
])
def test_urdf_command_errors_are_one_line_messages(tmp_path, capsys, arguments, message):
    assert main(["urdf", str(GANTRY3), *arguments, "--name", "urdf_test",
                 "--out", str(tmp_path / "urdf_test"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(message) and "Traceback" not in err
    assert not (tmp_path / "urdf_test").exists()


def test_limits_are_read_from_the_urdf_and_can_be_overridden():
    """<limit lower upper effort velocity> become limits.position, limits.effort and
    limits.velocity; a continuous joint has no travel; a joint without an effort leaves the
    actuators unlimited; the user's own limits replace the URDF's."""
    text = _chain(_joint("j1", "prismatic", "base", "l1",
                         '<limit lower="-0.4" upper="0.6" effort="30" velocity="1"/>'),
                  _link("l1"),
                  _joint("j2", "revolute", "l1", "l2",
                         '<limit lower="-1.5" upper="2.0" effort="8" velocity="1"/>'),
                  _link("l2"),
                  _joint("j3", "continuous", "l2", "l3"), _link("l3"))
    chain = chain_from_urdf_string(text, "j3")
    assert chain.limits == {"position": [(-0.4, 0.6), (-1.5, 2.0), None], "effort": [30.0, 8.0],
                            "velocity": [1.0, 1.0, None]}
    design = make_design("limited", chain.robot, limits=chain.limits)
    assert design.limits.position == ((-0.4, 0.6), (-1.5, 2.0), None)
    assert design.limits.effort == (30.0, 8.0)
    assert design.limits.velocity == (1.0, 1.0, None)
    mine = make_design("mine", chain.robot, limits=dict(position=[(-2.0, 2.0), None, None]))
    assert mine.limits.position == ((-2.0, 2.0), None, None) and mine.limits.effort is None
    no_effort = chain_from_urdf_string(_two_links_then(), "j2")
    assert no_effort.effort is None and no_effort.limits["effort"] is None
    assert "velocity" not in no_effort.limits and no_effort.velocity == (None, None)
    bad = _chain(_joint("j1", "revolute", "base", "l1",
                        '<limit lower="1.0" upper="-1.0" effort="3" velocity="1"/>'),
                 _link("l1"), _joint("j2", "revolute", "l1", "l2"), _link("l2"))
    with pytest.raises(ValidationError, match="<limit>"):
        chain_from_urdf_string(bad, "j2")


def test_urdf_command_records_the_urdf_limits(tmp_path):
    import json

    out = tmp_path / "rail"
    assert main(["urdf", str(RAIL_ARM), "--passive", "pole", "--name", "rail", "--out", str(out),
                 "--quiet"]) == 0
    limits = json.loads((out / "manifest.json").read_text())["limits"]
    assert limits["position"] == [[-50.0, 50.0], [-2.5, 2.5], [-2.5, 2.5], None]
    assert limits["effort"] == [200.0, 40.0, 20.0]
    assert limits["velocity"] == [5.0, 4.0, 4.0, None]
