"""What the adaptation learns: the distance of the learned gains from the *true* plant's ideal
gains over the operating region, at the controller-state snapshots of a simulation.

For a HONN controller with weights ``Ŵ(t)`` the networks (30)–(31) and (47) give
``K̂(x), L̂(x), T̂(x), Ĝ(x)`` and ``v̂(z)``. The ideal values are (26)–(27) of the true
(mis-modelled) plant at the steady-state LQR gains ``K_d, C_d`` (those the networks are meant to
converge to) and ``v*`` of (46) on the true plant. For each block ``X`` the error is the relative
RMS over ``N`` points drawn uniformly from the controller's operating region (the fit region of
the design, :attr:`~pjnn_sym.controller.Controller.region`):

    ε_X(t) = sqrt(Σ_k ‖X̂(x_k; t) - X*(x_k)‖_F²) / sqrt(Σ_k ‖X*(x_k)‖_F²)

so zero weights give ``ε = 1`` and a network that has learned the true plant ``ε → 0``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from .controller import Controller, _generator_symbols, candidates
from .gains import ideal_gains
from .partition import Partition

if TYPE_CHECKING:
    from .design import Reference
    from .lqr import FiniteHorizonLqr

BLOCKS = ("K", "L", "T", "G", "v")


@dataclass(frozen=True)
class LearningError:
    """``error[block]``: ``(paths, snapshots)`` relative RMS errors at the times ``t``."""

    t: np.ndarray
    error: dict
    samples: int

    def median(self, block: str) -> np.ndarray:
        """The median over the paths of block ``block``'s error, per snapshot."""
        return np.median(self.error[block], axis=0)

    def reduction(self, block: str) -> float:
        """The median over the paths of ``ε(start) / ε(end)`` (> 1: the error fell)."""
        first, last = self.error[block][:, 0], self.error[block][:, -1]
        with np.errstate(divide="ignore", invalid="ignore"):
            return float(np.median(first / last))


def ideal_values(spec: Reference, lqr: FiniteHorizonLqr, true_part: Partition,
                 states: np.ndarray, zs: np.ndarray) -> dict:
    """The true plant's ideal ``K, L, T, G`` (26)–(27) at the steady-state gains of ``lqr`` at
    the ``states`` rows and ``v*`` (46) of the target of ``spec`` (the design's reference
    specification) at the ``zs`` rows (``(N, entries)`` arrays, gain entries in column-major
    order per block)."""
    n_a = true_part.n_a
    d = true_part.dynamics
    Md = spec.weights.M_d
    P_inf = lqr.P_inf
    fn = ideal_gains(true_part).function()
    batch = fn.map(states.shape[0])
    n = d.n
    values = batch(states[:, :n].T, states[:, n:].T, np.tile(Md, (1, states.shape[0])),
                   np.tile(P_inf[n_a:, :n_a], (1, states.shape[0])),
                   np.tile(P_inf[n_a:, n_a:], (1, states.shape[0])))
    out = {}
    for key, value in zip(("K", "L", "T", "G"), values):
        rows, cols = fn.size_out(key)
        out[key] = np.array(value).reshape(rows, states.shape[0], cols) \
            .transpose(1, 2, 0).reshape(states.shape[0], -1)  # column-major entries
    z, v_star = _generator_symbols(true_part, spec.target)
    v_fn = ca.Function("v_star_true", [z], [v_star]).map(zs.shape[0])
    out["v"] = np.array(v_fn(zs.T)).T
    return out


def _region_samples(box: dict, names: tuple, count: int, rng) -> np.ndarray:
    lo = np.array([box[nm][0] for nm in names])
    hi = np.array([box[nm][1] for nm in names])
    return rng.uniform(lo, hi, (count, len(names)))


def learning_error(controller: Controller, spec: Reference, lqr: FiniteHorizonLqr,
                   true_part: Partition, t: np.ndarray, snapshots: np.ndarray,
                   samples: int = 400, seed: int = 11) -> LearningError:
    """The errors ``ε_X(t)`` of every block at each snapshot of each path.

    Parameters
    ----------
    controller : Controller
        A HONN controller (with its bases).
    spec : pjnn_sym.design.Reference
        The design's reference specification (target, ``M_d``) the controller was designed for.
    lqr : FiniteHorizonLqr
        The reference stage's LQR (its steady-state gains enter the ideal gains).
    true_part : Partition
        The true plant's partition.
    t : (k,) array
        Snapshot times.
    snapshots : (paths, k, nxc) array
        The controller state at those times (:attr:`~pjnn_sym.simulate.Paths.snapshots`).
    """
    if controller.basis is None:
        raise ValueError("learning_error needs a HONN controller (mode 'honn')")
    state_names, generator_names = candidates(true_part)
    rng = np.random.default_rng(seed)
    states = _region_samples(controller.region["state"], state_names, samples, rng)
    zs = _region_samples(controller.region["generator"], generator_names, samples, rng)
    ideal = ideal_values(spec, lqr, true_part, states, zs)
    basis, basis_v = controller.basis, controller.basis_v
    S = basis.expression(states[:, [state_names.index(c) for c in basis.inputs]].T)  # (l, N)
    S_v = basis_v.expression(zs[:, [generator_names.index(c) for c in basis_v.inputs]].T)
    n_a = true_part.n_a
    shapes = {"K": (n_a, 2 * n_a), "L": (n_a, 2), "T": (n_a, n_a), "G": (n_a, 1), "v": (n_a, 1)}
    error = {}
    for key in BLOCKS:
        blk = controller.block(f"W_{key}")
        rows, cols = shapes[key]
        neurons = S_v if key == "v" else S
        weights = snapshots[:, :, blk.offset:blk.offset + blk.length]
        # stored W[(i·cols + j)·l + k] -> (paths, k, rows, cols, l)
        W = weights.reshape(weights.shape[0], weights.shape[1], rows, cols, neurons.shape[0])
        estimate = np.einsum("pkijl,ln->pknji", W, neurons)  # (paths, k, N, cols, rows)
        estimate = estimate.reshape(*estimate.shape[:3], -1)  # column-major entries
        scale = np.sqrt(np.sum(ideal[key] ** 2))
        error[key] = np.sqrt(np.sum((estimate - ideal[key][None, None]) ** 2, axis=(2, 3))) \
            / scale
    return LearningError(np.asarray(t, dtype=float), error, samples)
