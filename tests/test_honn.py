"""Stage 'honn': the basis (size, index sets, boundedness), the block-wise operator and the
least-squares fit of initial weights."""

from __future__ import annotations

from math import comb

import casadi as ca
import numpy as np
import pytest

from pjnn_sym import ValidationError
from pjnn_sym.honn import blockwise, exponents, fit_weights, make_basis


@pytest.mark.parametrize("d, order", [(1, 0), (1, 4), (2, 3), (3, 2), (5, 3)])
def test_index_sets_are_all_monomials_up_to_the_order(d, order):
    powers = exponents(d, order)
    assert powers.shape == (comb(d + order, order), d)
    assert len({tuple(r) for r in powers}) == powers.shape[0]  # distinct neurons
    assert powers.sum(axis=1).max() == order and powers.min() >= 0
    assert tuple(powers[0]) == (0,) * d  # the constant neuron first


def test_basis_is_bounded_and_of_the_configured_size():
    basis = make_basis(("a", "b", "c"), [0.3, 2.0, 10.0], 3)
    assert basis.size == comb(3 + 3, 3) == 20
    z = ca.SX.sym("z", 3)
    fn = ca.Function("S", [z], [basis.expression(z)])
    rng = np.random.default_rng(0)
    points = np.vstack([rng.normal(0, 1e3, (500, 3)), rng.uniform(-1, 1, (500, 3)),
                        [[1e300, -1e300, 0.0]]])
    values = np.array(fn.map(points.shape[0])(points.T))
    assert values.shape == (20, points.shape[0])
    assert np.all(np.isfinite(values)) and np.max(np.abs(values)) <= 1.0
    # numpy and CasADi evaluations agree
    assert np.allclose(basis.expression(points[:-1].T), values[:, :-1], rtol=0, atol=1e-15)


def test_blockwise_operator_is_entrywise_inner_products():
    rows, cols, l = 2, 3, 4
    rng = np.random.default_rng(1)
    W = rng.normal(size=rows * cols * l)
    S = rng.normal(size=l)
    got = np.array(ca.Function("b", [], [blockwise(ca.DM(W), ca.DM(S), rows, cols)])()["o0"])
    expected = np.array([[W[(i * cols + j) * l:(i * cols + j + 1) * l] @ S for j in range(cols)]
                         for i in range(rows)])
    assert got.shape == (rows, cols)
    assert np.max(np.abs(got - expected)) < 1e-14


def test_fit_recovers_weights_of_a_function_in_the_span():
    basis = make_basis(("x", "y"), [1.0, 1.0], 3)
    rng = np.random.default_rng(2)
    truth = rng.normal(size=(2, basis.size))
    z = rng.uniform(-1.5, 1.5, (800, 2))
    targets = (truth @ basis.expression(z.T)).T
    fit = fit_weights(basis, z, targets, ridge=0.0)
    assert np.max(np.abs(fit.weights - truth)) < 1e-9
    assert fit.relative() < 1e-10


def test_fit_error_is_measured_on_held_out_points():
    basis = make_basis(("x",), [1.0], 2)
    rng = np.random.default_rng(3)
    z = rng.uniform(-1, 1, (400, 1))
    fit = fit_weights(basis, z, np.sin(6 * z))  # not representable at order 2
    assert fit.relative() > 0.1


@pytest.mark.parametrize("kwargs, field", [
    (dict(inputs=("a",), scale=[0.0], order=2), "honn.scale"),
    (dict(inputs=("a", "b"), scale=[1.0], order=2), "honn.scale"),
    (dict(inputs=("a",), scale=[1.0], order=-1), "honn.order"),
    (dict(inputs=("a",), scale=[1.0], order=1.5), "honn.order"),
    (dict(inputs=tuple("abcdefgh"), scale=[1.0] * 8, order=6), "honn.order"),
])
def test_bad_basis_is_rejected_by_name(kwargs, field):
    with pytest.raises(ValidationError, match=field.replace(".", r"\.")):
        make_basis(**kwargs)
