"""The pipeline's stage results: each stage is present exactly when the design asks for it, an
absent stage's fields are refused by name, and each decision (the reference table, the
plausibility bounds, the generator's acceleration bound) is made once, by its stage."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from pjnn_sym import codegen
from pjnn_sym import controller as controller_module
from pjnn_sym import pipeline
from pjnn_sym.controller import design_controller
from pjnn_sym.design import make_design
from pjnn_sym.errors import ModelError
from pjnn_sym.examples import planar_chain
from pjnn_sym.plausible import plausibility_bounds
from pjnn_sym.stages import Build, ControlDesign, Mechanics, ReferenceDesign


@pytest.fixture(scope="module")
def model_only():
    """A two-link chain designed without a reference design: only the model stage."""
    return pipeline.build(make_design("chain_only", planar_chain(2)))


def test_stages_present_exactly_when_asked(builds, model_only):
    assert isinstance(model_only.mechanics, Mechanics)
    assert model_only.reference is None and model_only.control is None
    for name, b in builds.items():
        assert isinstance(b.reference, ReferenceDesign), name
        assert (b.control is None) == (b.design.controller is None), name
        if b.control is not None:
            assert isinstance(b.control, ControlDesign)
            assert (b.control.estimator is None) == (b.design.sensing is None), name


@pytest.mark.parametrize("field,stage", [("plan", "reference"), ("lqr", "reference"),
                                         ("generator", "reference"),
                                         ("controller", "controller"),
                                         ("plant_step", "controller"),
                                         ("estimator", "controller"),
                                         ("bounds", "controller")])
def test_an_absent_stage_is_named_not_none(model_only, field, stage):
    """Reading a field of a stage the design does not have raises, naming the stage and the
    field (it used to read None, and every caller had to test for it)."""
    with pytest.raises(ModelError, match=rf"'chain_only' has no {stage} stage, so no {field}"):
        getattr(model_only, field)


def test_model_fields_read_through(model_only):
    m = model_only.mechanics
    assert model_only.dynamics is m.dynamics and model_only.partition is m.partition
    assert model_only.model is m.functions and model_only.model_method == m.method


def test_a_control_stage_needs_its_reference_stage(builds):
    cart = builds["cart_pendulum"]
    with pytest.raises(ModelError, match="needs the reference stage"):
        Build(cart.design, cart.mechanics, None, cart.control)


def test_model_only_design_generates_without_reference_files(model_only):
    files = codegen.generate(model_only).files
    assert "chain_only.c" in files and "manifest.json" in files
    assert "plan.csv" not in files and "chain_only_api.c" not in files


def test_reference_table_is_built_once_by_its_stage(builds, monkeypatch):
    """The controller and the generated reference_gains read the reference stage's table:
    with the builder gone, a controller is designed and the folder generated, and the
    exported gains are the table's first columns."""
    cart = builds["cart_pendulum"]

    def gone(*_):
        raise AssertionError("reference_table was called again")

    monkeypatch.setattr(controller_module, "reference_table", gone)
    monkeypatch.setattr(pipeline, "reference_table", gone)
    config = dataclasses.replace(cart.design.controller, init="zero")
    zero = design_controller(cart.design, cart.mechanics, cart.reference, config)
    assert zero.nxc == cart.controller.nxc
    gains = codegen.reference_gains_function(cart.design.name, cart)
    for t in (0.0, 3.3, 19.99, 40.0):
        values = np.array(cart.reference.table(t)).ravel()
        Kd, Cd, F_eta = (np.array(v).ravel(order="F") for v in gains(t))
        n = Kd.size
        np.testing.assert_array_equal(np.concatenate([Kd, Cd, F_eta]),
                                      values[:2 * n + F_eta.size])


def test_stage_decisions_are_recorded_and_used(builds):
    """The acceleration bound the controller was built with is its record of it (the cart's is
    20 N / (M + m)), the control stage's plausibility bounds are those of plausible.py, and
    the manifest states both as recorded."""
    seen = set()
    for name, b in builds.items():
        if b.control is None:
            continue
        expected = controller_module.accel_bound(b.controller.config, b.design.limits.effort,
                                                 b.partition, b.plan.q0)
        if expected is None:
            assert b.controller.a_max is None, name
        else:
            np.testing.assert_array_equal(b.controller.a_max, expected)
            seen.add(name)
        assert b.bounds == plausibility_bounds(b.design, b.dynamics, b.plan), name
        manifest = json.loads(codegen.generate(b).files["manifest.json"])
        assert manifest["limits"]["plausible"]["x_max"] == list(b.bounds.upper), name
    assert "cart_pendulum" in seen
    np.testing.assert_allclose(builds["cart_pendulum"].controller.a_max, [20.0 / 2.63],
                               rtol=1e-12)
