"""Stage 'honn' — the high-order neural network basis and its block-wise operator (paper IV-B,
V; the basis reading of docs/method.md).

A HONN of order ``p`` on inputs ``z ∈ R^d`` has the neurons

    s_k(z) = Π_j s(z_j / c_j)^{d_j(k)},     Σ_j d_j(k) ≤ p,

one per exponent vector ``d(k)`` (the neuron index sets ``I_k`` are the inputs with
``d_j(k) > 0``), so ``l = C(d + p, p)`` neurons including the constant one. ``s = tanh`` is the
bounded sigmoid (|s| < 1, hence |s_k| ≤ 1) and ``c_j > 0`` scales input ``j`` so that the
operating region maps to about ``[-1, 1]``. The block-wise operator ``⟨·⟩`` of [12] takes a
weight array ``W`` of shape ``(rows, cols, l)`` to the matrix ``[W_ijᵀ S]`` (``rows × cols``).

Initial weights are zero (the paper's setting) or fitted offline by least squares to a
target over sampled points of the operating region (:func:`fit_weights`).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from . import validate
from .errors import ValidationError

MAX_NEURONS = 2000


def exponents(d: int, order: int) -> np.ndarray:
    """All exponent vectors of ``d`` inputs with total degree ≤ ``order``, graded then
    lexicographic (deterministic), shape ``(C(d + order, order), d)``."""
    rows = [e for degree in range(order + 1)
            for e in sorted((c for c in itertools.product(range(degree + 1), repeat=d)
                             if sum(c) == degree), reverse=True)]
    return np.array(rows, dtype=int).reshape(len(rows), d)  # d = 0: the constant neuron only


@dataclass(frozen=True)
class Basis:
    """A HONN basis ``S(z)``.

    Attributes
    ----------
    inputs : tuple of str
        Names of the inputs, in order.
    scale : tuple of float
        ``c_j`` (units of input ``j``).
    order : int
    powers : (l, d) int array
        The exponents ``d_j(k)``.
    """

    inputs: tuple
    scale: tuple
    order: int
    powers: np.ndarray

    @property
    def size(self) -> int:
        """The number of neurons ``l``."""
        return int(self.powers.shape[0])

    def expression(self, z):
        """``S(z)`` (length ``l``) for a CasADi vector ``z`` of the basis inputs, or for a numpy
        array of shape ``(d, N)`` (then ``(l, N)``)."""
        symbolic = isinstance(z, (ca.SX, ca.MX))
        tanh = ca.tanh if symbolic else np.tanh
        sig = [tanh(z[j] / c) for j, c in enumerate(self.scale)]
        one = ca.DM(1.0) if symbolic else np.ones(np.shape(z)[1:])
        neurons = []
        for row in self.powers:
            value = one
            for j, power in enumerate(row):
                if power:
                    value = value * sig[j] ** int(power)
            neurons.append(value)
        return ca.vertcat(*neurons) if symbolic else np.array(neurons, dtype=float)

    def evaluate(self, z: np.ndarray) -> np.ndarray:
        """``S`` at the rows of ``z`` (``(N, d)`` → ``(N, l)``), evaluated by CasADi like the
        generated code (numpy's vectorised ``tanh`` may differ in the last bit between CPUs)."""
        z = np.asarray(z, dtype=float)
        count = z.shape[0]
        z = z.reshape(count, len(self.inputs))
        symbol = ca.SX.sym("z", len(self.inputs))
        fn = ca.Function("basis", [symbol], [self.expression(symbol)])
        return np.array(fn.map(count)(z.T)).T.reshape(count, self.size)

    def as_dict(self) -> dict:
        """The basis for the manifest: inputs, scales, order, neuron count, sigmoid."""
        return {"inputs": list(self.inputs), "scale": [float(c) for c in self.scale],
                "order": self.order, "neurons": self.size, "sigmoid": "tanh"}


def make_basis(inputs: tuple, scale, order: int, field: str = "honn",
               order_name: str = "order") -> Basis:
    """Validate and build a basis.

    Parameters
    ----------
    inputs : tuple of str
        Input names (may be empty: the basis is then the constant neuron).
    scale : array
        One positive scale ``c_j`` per input.
    order : int
        Total degree ``p >= 0``.
    field, order_name : str
        Names used in error messages (``<field>.<order_name>``, ``<field>.scale``).
    """
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 0:
        raise ValidationError(f"{field}.{order_name}", f"{order!r}", "an integer >= 0")
    scale = validate.check_array(f"{field}.scale", scale, (len(inputs),))
    if np.any(scale <= 0.0):
        raise ValidationError(f"{field}.scale", f"{scale.tolist()} has entries <= 0",
                              "one positive scale per basis input")
    powers = exponents(len(inputs), int(order))
    if powers.shape[0] > MAX_NEURONS:
        raise ValidationError(f"{field}.{order_name}", f"{order} on {len(inputs)} inputs gives "
                              f"{powers.shape[0]} neurons", f"at most {MAX_NEURONS} neurons "
                              "(lower the order or select fewer inputs)")
    return Basis(tuple(inputs), tuple(float(c) for c in scale), int(order), powers)


def blockwise(W, S, rows: int, cols: int):
    """The block-wise operator ``W ⟨·⟩ S = [W_ijᵀ S]`` of [12], a ``rows × cols`` matrix.

    ``W`` holds the weight vectors ``W_ij ∈ R^l`` in the order ``W[(i·cols + j)·l + k]``
    (row-major over the entries, then neuron ``k``); ``S`` is the basis output (length ``l``).
    """
    size = S.shape[0]
    return ca.reshape(ca.reshape(W, size, rows * cols).T @ S, cols, rows).T


@dataclass(frozen=True)
class Fit:
    """A least-squares fit of HONN weights: weights ``(outputs, l)`` and the held-out error."""

    weights: np.ndarray
    rms: np.ndarray  # (outputs,) held-out RMS error
    scale: np.ndarray  # (outputs,) RMS of the target on the held-out points
    samples: int

    def relative(self) -> float:
        """Worst held-out RMS error relative to the target's RMS (0 where the target is 0)."""
        ratio = np.where(self.scale > 0, self.rms / np.where(self.scale > 0, self.scale, 1), 0)
        return float(np.max(ratio)) if ratio.size else 0.0


def fit_weights(basis: Basis, z: np.ndarray, targets: np.ndarray, ridge: float = 1e-10,
                holdout: float = 0.25) -> Fit:
    """Least-squares weights with ``Wᵀ S(z) ≈ target`` at the sample points.

    Parameters
    ----------
    z : (N, d)
        Sample points of the basis inputs.
    targets : (N, outputs)
        Values to approximate (one column per scalar gain entry).
    ridge : float
        Tikhonov weight relative to the largest singular value squared (conditioning only).
    holdout : float
        Fraction of the points kept out of the fit and used to measure it.
    """
    S = basis.evaluate(z)  # (N, l)
    count = S.shape[0]
    cut = int(round(count * (1.0 - holdout)))
    A, b = S[:cut], targets[:cut]
    lam = ridge * np.linalg.norm(A, 2) ** 2
    lhs = np.vstack([A, np.sqrt(lam) * np.eye(basis.size)])
    rhs = np.vstack([b, np.zeros((basis.size, b.shape[1]))])
    W = np.linalg.lstsq(lhs, rhs, rcond=None)[0]  # (l, outputs)
    residual = S[cut:] @ W - targets[cut:]
    rms = np.sqrt(np.mean(residual ** 2, axis=0))
    scale = np.sqrt(np.mean(targets[cut:] ** 2, axis=0))
    return Fit(W.T, rms, scale, count)
