"""Monte Carlo simulation of the closed loop of the generated Functions.

The closed-loop period is ``controller_step`` then ``plant_step``: the very Functions that are
generated to C (one source of truth). The default engine compiles them (CasADi's C with the
loop of :mod:`pjnn_sym.runner`, ``gcc -O2``) and runs every path in one C call; the ``casadi``
engine, the cross-check of the tests, composes them symbolically, folds a chunk of periods with
``mapaccum`` and evaluates all paths at once with ``map``. Both return the same :class:`Paths`
(to rounding). Common random numbers: path ``i`` of every controller uses the same increments
``dW`` (seed ``seeds[i]``), so the controllers are compared on the same noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from . import validate
from .errors import ValidationError
from .sde import brownian_increments

CHUNK = 200
ENGINES = ("compiled", "casadi")


@dataclass(frozen=True)
class Paths:
    """Simulated paths.

    Attributes
    ----------
    t : (steps + 1,)
    x : (paths, steps + 1, 2n)
        Plant state.
    tau : (paths, steps, n - 1)
        Actuator effort of each period.
    signals : (paths, steps, m) or None
        The controller monitor's signals (named by ``signal_names``).
    snapshot_t : (k,) or None
        Times of the controller-state snapshots (``simulate(..., snapshot_every=...)``).
    snapshots : (paths, k, nxc) or None
        The controller state ``xc`` at ``snapshot_t`` (the initial state first).
    """

    t: np.ndarray
    x: np.ndarray
    tau: np.ndarray
    signals: np.ndarray | None
    signal_names: tuple
    seeds: tuple
    label: str
    snapshot_t: np.ndarray | None = None
    snapshots: np.ndarray | None = None

    def signal(self, name: str) -> np.ndarray:
        """All columns of signal ``name`` (``e`` → ``e[0]``, ``e[1]``, …), ``(paths, steps, k)``."""
        idx = [i for i, s in enumerate(self.signal_names) if s == name or s.startswith(name + "[")]
        if not idx or self.signals is None:
            raise KeyError(f"no signal {name!r}; known: {self.signal_names}")
        return self.signals[:, :, idx]


def closed_loop_period(controller_step: ca.Function, plant_step: ca.Function,
                       monitor: ca.Function | None = None) -> ca.Function:
    """One closed-loop period as a CasADi Function.

    Parameters
    ----------
    controller_step : Function ``(xc, x, t) -> (xc_next, tau_a)``
    plant_step : Function ``(x, tau_a, dW) -> x_next``
    monitor : Function ``(xc, x, t) -> signals``, optional

    Returns
    -------
    Function ``(xc, x, t, dW) -> (xc_next, x_next, tau_a, signals)``: the controller acts on
    the state at the start of the period, the plant then advances with that ``tau_a``.
    """
    nxc = controller_step.size1_in(0)
    nx = controller_step.size1_in(1)
    nw = plant_step.size1_in(2)
    xc, x, t, dW = ca.MX.sym("xc", nxc), ca.MX.sym("x", nx), ca.MX.sym("t"), ca.MX.sym("dW", nw)
    xc_next, tau = controller_step(xc, x, t)
    x_next = plant_step(x, tau, dW)
    signals = monitor(xc, x, t) if monitor is not None else ca.MX.zeros(0, 1)
    return ca.Function("closed_loop_period", [xc, x, t, dW], [xc_next, x_next, tau, signals],
                       ["xc", "x", "t", "dW"], ["xc_next", "x_next", "tau_a", "signals"])


def simulate(controller_step: ca.Function, xc0: np.ndarray, plant_step: ca.Function,
             x0: np.ndarray, seeds, dt: float, t0: float, t_end: float,
             monitor: ca.Function | None = None, signal_names: tuple = (), label: str = "",
             progress: bool = True, increments: np.ndarray | None = None,
             snapshot_every: int | None = None, engine: str = "compiled") -> Paths:
    """Simulate one path per seed (and per row of ``x0``) from ``t0`` to ``t_end``.

    Parameters
    ----------
    x0 : (paths, 2n) or (2n,)
        Initial plant states (one row per path, or one for all).
    seeds : sequence of int
        One seed per path (its ``dW``, :func:`~pjnn_sym.sde.brownian_increments`).
    increments : (paths, steps, n), optional
        Use these increments instead of drawing them from the seeds.
    snapshot_every : int, optional
        Keep the controller state every this many periods (and at the start).
    engine : {"compiled", "casadi"}
        The compiled runner (default), or CasADi's virtual machine.
    """
    if engine not in ENGINES:
        raise ValidationError("engine", f"{engine!r}", f"one of {ENGINES}")
    dt = validate.check_positive("dt", dt, "s")
    if not t_end > t0:
        raise ValidationError("t_end", f"{t_end!r} s is not after t0 = {t0!r} s", "t_end > t0")
    seeds = tuple(int(s) for s in seeds)
    paths = len(seeds)
    if paths < 1:
        raise ValidationError("seeds", "is empty", "at least one seed")
    nx = controller_step.size1_in(1)
    nw = plant_step.size1_in(2)
    x0 = np.asarray(x0, dtype=float)
    if x0.shape not in ((nx,), (paths, nx)) or not np.all(np.isfinite(x0)):
        raise ValidationError("x0", f"has shape {x0.shape}", f"finite, shape ({nx},) or "
                              f"({paths}, {nx}) for {paths} path(s)")
    x0 = np.broadcast_to(x0, (paths, nx)).copy()
    xc0 = np.asarray(xc0, dtype=float).ravel()
    if xc0.size != controller_step.size1_in(0):
        raise ValidationError("xc0", f"has {xc0.size} entries",
                              f"{controller_step.size1_in(0)} (the controller's state)")
    steps = int(round((t_end - t0) / dt))
    if steps < 1 or abs(steps * dt - (t_end - t0)) > 1e-9 * max(1.0, abs(t_end - t0)):
        raise ValidationError("t_end", f"the horizon {t_end - t0!r} s is not a whole number "
                              f"(>= 1) of periods dt = {dt!r} s", "t_end - t0 = k dt, k >= 1")
    t = t0 + dt * np.arange(steps + 1)
    if increments is None:
        increments = np.stack([brownian_increments(s, steps, nw, dt) for s in seeds])
    elif np.shape(increments) != (paths, steps, nw):
        raise ValidationError("increments", f"has shape {np.shape(increments)}",
                              f"({paths}, {steps}, {nw}): paths x periods x joints")
    if snapshot_every is not None and (isinstance(snapshot_every, bool) or not isinstance(
            snapshot_every, (int, np.integer)) or snapshot_every < 1):
        raise ValidationError("snapshot_every", f"{snapshot_every!r}", "an integer >= 1 or None")
    if engine == "compiled":
        return _compiled(controller_step, xc0, plant_step, x0, seeds, dt, t, increments,
                         monitor, tuple(signal_names), label, snapshot_every)
    period = closed_loop_period(controller_step, plant_step, monitor)
    m = period.size1_out(3)
    chunk = min(CHUNK, steps)
    folded = period.mapaccum("chunk", chunk, 2).map(paths, "thread", 2)
    xc = np.tile(xc0.reshape(-1, 1), (1, paths))
    x = x0.T.copy()
    xs = np.empty((paths, steps + 1, nx))
    xs[:, 0] = x0
    taus = np.empty((paths, steps, controller_step.size1_out(1)))
    signals = np.empty((paths, steps, m)) if m else None
    kept, kept_steps = [xc.T.copy()], [0]
    bar = _progress(steps, label) if progress else None
    k = 0
    while k < steps:
        size = min(chunk, steps - k)
        fn = folded if size == chunk else period.mapaccum("tail", size, 2).map(paths, "thread", 2)
        tt = np.tile(t[k:k + size], paths).reshape(1, -1)
        dW = increments[:, k:k + size].transpose(2, 0, 1).reshape(nw, -1)
        xc_h, x_h, tau_h, sig_h = fn(xc, x, tt, dW)
        x_h = np.array(x_h).reshape(nx, paths, size)
        xs[:, k + 1:k + 1 + size] = x_h.transpose(1, 2, 0)
        taus[:, k:k + size] = np.array(tau_h).reshape(-1, paths, size).transpose(1, 2, 0)
        if m:
            signals[:, k:k + size] = np.array(sig_h).reshape(m, paths, size).transpose(1, 2, 0)
        xc_h = np.array(xc_h).reshape(-1, paths, size)
        if snapshot_every is not None:
            for j in range(size):
                if (k + j + 1) % snapshot_every == 0:
                    kept.append(xc_h[:, :, j].T.copy())
                    kept_steps.append(k + j + 1)
        xc = xc_h[:, :, -1]
        x = x_h[:, :, -1]
        k += size
        if bar is not None:
            bar.update(size)
    if bar is not None:
        bar.close()
    if snapshot_every is None:
        return Paths(t, xs, taus, signals, tuple(signal_names), seeds, label)
    return Paths(t, xs, taus, signals, tuple(signal_names), seeds, label, t[kept_steps],
                 np.stack(kept, axis=1))


def _compiled(controller_step, xc0, plant_step, x0, seeds, dt, t, increments, monitor,
              signal_names, label, snapshot_every) -> Paths:
    """:func:`simulate` by the compiled runner (one C call for every path)."""
    from .runner import program, run_block

    x, tau_a, dW = (ca.MX.sym(plant_step.name_in(i), plant_step.sparsity_in(i))
                    for i in range(3))
    unused = ca.MX.sym("p")  # the runner's plant takes parameters; this one has its own
    plant = ca.Function("plant", [x, tau_a, dW, unused], [plant_step(x, tau_a, dW)],
                        ["x", "tau_a", "dW", "p"], ["x_next"])
    prog = program(controller_step, plant, monitor, label)
    steps = t.size - 1
    block = run_block(prog, x0, xc0, np.zeros(1), seed=0, first_path=0, steps=steps, t0=t[0],
                      dt=dt, q_bd=np.zeros(steps + 1), window=(0, steps), fall_angle=np.inf,
                      increments=increments, stop_on_fall=False, record=True,
                      snapshot_every=snapshot_every)
    signals = block.signals if monitor is not None and block.signals is not None else None
    if snapshot_every is None:
        return Paths(t, block.x, block.tau, signals, signal_names, seeds, label)
    kept = np.arange(0, steps + 1, snapshot_every)
    return Paths(t, block.x, block.tau, signals, signal_names, seeds, label, t[kept],
                 block.snapshots)


def _progress(total: int, label: str):
    from tqdm import tqdm

    return tqdm(total=total, desc=label or "simulate", unit="step", leave=False,
                mininterval=0.5)
