"""Stage 1: every validation rule rejects its bad input with a message naming the field."""

from __future__ import annotations

import re

import pytest

from pjnn_sym import Link, Robot, ValidationError, make_design, rod_inertia
from pjnn_sym.workflow import run_design

GOOD_INERTIA = rod_inertia(0.2, 0.3, along="z")


def cart(**overrides):
    args = dict(name="cart", joint="prismatic", axis=(1, 0, 0), mass=2.0)
    args.update(overrides)
    return Link(**args)


def pole(**overrides):
    args = dict(name="pole", joint="revolute", axis=(0, 1, 0), mass=0.2, com=(0, 0, 0.15),
                inertia=GOOD_INERTIA, actuated=False)
    args.update(overrides)
    return Link(**args)


@pytest.mark.parametrize("overrides, field, message", [
    (dict(mass=-1.0), r"link \(pole\)\.mass", r"-1\.0 kg is not positive; expected a value > 0 kg"),
    (dict(mass=0.0), r"link \(pole\)\.mass", r"is not positive"),
    (dict(mass=float("nan")), r"link \(pole\)\.mass", r"not finite"),
    (dict(axis=(0, 0, 0)), r"link \(pole\)\.axis", r"zero length; expected a non-zero 3-vector"),
    (dict(axis=(0, 1)), r"link \(pole\)\.axis", r"shape \(2,\); expected shape \(3,\)"),
    (dict(joint="spherical"), r"link \(pole\)\.joint", r"'spherical' is not a known option; expected one of 'revolute', 'prismatic'"),
    (dict(inertia=((1, 0.5, 0), (0, 1, 0), (0, 0, 1))), r"link \(pole\)\.inertia", r"not symmetric"),
    (dict(inertia=((-1, 0, 0), (0, 1, 0), (0, 0, 1))), r"link \(pole\)\.inertia", r"not positive semi-definite \(eigenvalues"),
    (dict(inertia=((1, 0, 0), (0, 1, 0), (0, 0, 3))), r"link \(pole\)\.inertia", r"violate the triangle inequality I1 \+ I2 >= I3"),
    (dict(com=(0, float("inf"), 0)), r"link \(pole\)\.com", r"non-finite"),
    (dict(name="2pole"), r"link \(2pole\)\.name", r"does not start with a letter"),
    (dict(actuated="no"), r"link \(pole\)\.actuated", r"not a bool"),
])
def test_link_rule_rejects_with_named_message(overrides, field, message):
    with pytest.raises(ValidationError) as info:
        pole(**overrides)
    text = str(info.value)
    assert re.search(field, text), text
    assert re.search(message, text), text


def test_robot_rules():
    with pytest.raises(ValidationError, match=r"robot\.links: has 1 link\(s\); expected at least two"):
        Robot("r", (pole(),))
    with pytest.raises(ValidationError, match=r"robot\.links\[1\] \(pole\)\.actuated: passive joints are none; "
                       r"expected exactly one passive joint"):
        Robot("r", (cart(), pole(actuated=True)))
    with pytest.raises(ValidationError, match=r"robot\.links\[0\] \(cart\)\.actuated: passive joints are "
                       r"\['cart', 'pole'\]"):
        Robot("r", (cart(actuated=False), pole()))
    with pytest.raises(ValidationError, match=r"robot\.links\[0\] \(pole\)\.actuated: passive joints are \['pole'\]"):
        Robot("r", (pole(), cart(name="cart")))
    with pytest.raises(ValidationError, match=r"robot\.links\[1\]\.name: 'cart' is used twice"):
        Robot("r", (cart(), pole(name="cart")))
    with pytest.raises(ValidationError, match=r"robot\.gravity: has shape \(2,\)"):
        Robot("r", (cart(), pole()), gravity=(0, -9.81))
    with pytest.raises(ValidationError, match=r"robot\.links\[1\]: 'pole' is not a Link"):
        Robot("r", (cart(), "pole"))


def test_axis_is_normalised_and_fields_frozen():
    link = pole(axis=(0, 3, 4))
    assert link.axis == pytest.approx((0.0, 0.6, 0.8), abs=1e-15)
    with pytest.raises(Exception):
        link.mass = 1.0  # frozen dataclass


def test_design_name_validated():
    robot = Robot("r", (cart(), pole()))
    with pytest.raises(ValidationError, match=r"design\.name: 'bad-name' contains '-'"):
        make_design("bad-name", robot)


def test_rejection_happens_before_any_file_is_written(tmp_path):
    """A model the method cannot handle raises before the output folder exists."""
    from pjnn_sym import ModelError
    wheel = Link("wheel", "revolute", axis=(0, 1, 0), mass=0.5,
                 inertia=((0.01, 0, 0), (0, 0.02, 0), (0, 0, 0.01)), actuated=False)
    design = make_design("balanced_wheel", Robot("balanced_wheel", (cart(), wheel)))
    out = tmp_path / "out"
    with pytest.raises(ModelError, match="no inertial coupling"):
        run_design(design, out, quiet=True)
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []
