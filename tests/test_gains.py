"""Stage 'gains': substituting (23) with the ideal gains (26)–(27) into (11) yields (13)."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import DESIGNS, relative_error
from pjnn_sym.gains import ideal_gains, matching_residual
from pjnn_sym.sampling import sample_states


@pytest.mark.parametrize("name", DESIGNS)
def test_ideal_gain_identity(builds, name):
    gains = ideal_gains(builds[name].partition)
    assert matching_residual(gains, samples=50) < 1e-9


@pytest.mark.parametrize("name", DESIGNS)
def test_closed_forms_of_26_27(builds, name):
    """K = [-𝓜 M_d⁻¹ K_d, 𝓒_a - 𝓜 M_d⁻¹ C_d], L = [0, 𝓒_b], T = 𝓜 M_d⁻¹, G = 𝓖."""
    part = builds[name].partition
    fn = ideal_gains(part).function()
    n_a = part.n_a
    rng = np.random.default_rng(5)
    qs, dqs = sample_states(part.dynamics.robot, 20, seed=5)
    for q, dq in zip(qs, dqs):
        A = rng.normal(size=(n_a, n_a))
        Md, Kd, Cd = A @ A.T + np.eye(n_a), rng.normal(size=(n_a, n_a)), rng.normal(size=(n_a, n_a))
        K, L, T, G = (np.array(v) for v in fn(q, dq, Md, Kd, Cd))
        v = part.evaluate(q, dq)
        T_ref = v["calM"] @ np.linalg.inv(Md)
        assert relative_error(T, T_ref) < 1e-12
        assert relative_error(K, np.hstack([-T_ref @ Kd, v["calC_a"] - T_ref @ Cd])) < 1e-11
        assert relative_error(L, np.hstack([np.zeros((n_a, 1)), v["calC_b"]])) < 1e-12
        assert relative_error(G, v["calG"]) < 1e-12


def test_identity_fails_for_wrong_gains(builds):
    """The check can fail: dropping 𝓒_b from L breaks the matching on the Pendubot."""
    import dataclasses
    gains = ideal_gains(builds["pendubot"].partition)
    broken = dataclasses.replace(gains, L=0 * gains.L)
    assert matching_residual(broken) > 1e-3


@pytest.mark.parametrize("name", DESIGNS)
def test_generated_gains_from_the_model_functions_equal_the_symbolic_ones(builds, name):
    """The generated ideal_gains (closed forms of (26)-(27) on the outputs of mass_matrix,
    coriolis, gravity) equals the general form built from (12) and (14), to 1e-10 relative."""
    from pjnn_sym.codegen import casadi_functions, function_specs

    b = builds[name]
    functions = {fn.name(): fn for fn in casadi_functions(b, function_specs(b))}
    generated = functions[f"{name}_ideal_gains"]
    symbolic = b.gains.function()
    rng = np.random.default_rng(8)
    n, n_a = b.dynamics.n, b.dynamics.n - 1
    for _ in range(20):
        q, dq = rng.uniform(-1, 1, n), rng.normal(size=n)
        A = rng.normal(size=(n_a, n_a))
        Md = A @ A.T + 0.5 * np.eye(n_a)
        Kd, Cd = rng.normal(0, 10, (n_a, n_a)), rng.normal(0, 5, (n_a, n_a))
        for ours, theirs in zip(generated(q, dq, Md, Kd, Cd), symbolic(q, dq, Md, Kd, Cd)):
            assert relative_error(np.array(ours), np.array(theirs)) <= 1e-10
