"""Numeric evaluation of a CasADi Function from Python without the per-call conversion cost.

``fn(q, dq, t)`` with numpy arguments costs about 40-60 µs in CasADi's Python layer (the
arguments become DM and the results numpy again), most of the time of an ODE right-hand side
that scipy calls 10⁵ times. :func:`buffered` evaluates the same Function through
``Function.buffer()`` (CasADi's own low-overhead entry point, about 1 µs): the same compiled
evaluation on the same doubles, so the results are bit-identical to the ordinary call
(``tests/test_plan.py`` checks it).
"""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca
import numpy as np


class _Buffered:
    """``fn`` evaluated through its buffer; holds the Function, the buffer and the arrays the
    buffer points into for as long as it lives (``evaluate`` points into ``buffer``: it is
    never handed out on its own)."""

    def __init__(self, fn: ca.Function):
        self.fn = fn
        self.buffer, self.evaluate = fn.buffer()
        self.inputs = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        self.outputs = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        for i, array in enumerate(self.inputs):
            self.buffer.set_arg(i, memoryview(array))
        for i, array in enumerate(self.outputs):
            self.buffer.set_res(i, memoryview(array))

    def __call__(self, *args) -> tuple[np.ndarray, ...]:
        if len(args) != len(self.inputs):
            raise TypeError(f"{self.fn.name()} takes {len(self.inputs)} arguments, "
                            f"got {len(args)}")
        for array, value in zip(self.inputs, args):
            array[:] = np.ravel(value, order="F")
        self.evaluate()
        if self.buffer.ret():  # the ordinary call raises here; never return stale outputs
            raise RuntimeError(f"{self.fn.name()}: evaluation failed")
        return tuple(array.copy() for array in self.outputs)


def buffered(fn: ca.Function) -> Callable[..., tuple[np.ndarray, ...]]:
    """A callable ``call(*args) -> outputs`` evaluating ``fn`` numerically through its buffer.

    Parameters
    ----------
    fn : casadi.Function
        Every input and output dense (a sparse one falls back to the ordinary call).

    Returns
    -------
    callable
        ``call(*args)`` takes one float or array per input (flattened column-major, as CasADi
        stores a matrix) and returns a tuple of fresh 1-D arrays, one per output (column-major
        entries). The buffers are the callable's own: it is not re-entrant across threads.
    """
    dense = all(fn.sparsity_in(i).is_dense() for i in range(fn.n_in())) and \
        all(fn.sparsity_out(i).is_dense() for i in range(fn.n_out()))
    if dense:
        return _Buffered(fn)

    def ordinary(*args):
        return tuple(np.array(value).ravel(order="F") for value in fn.call(list(args)))
    return ordinary
