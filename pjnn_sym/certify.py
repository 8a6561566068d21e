"""Stage 'certify' — the generated controller, compiled, over the design's uncertainty envelope.

Before a design's deployable C is written, ``certify(build)`` runs the C that the folder will
hold — ``<name>.c``'s ``controller_step`` (behind ``estimator_step``, the encoders' quantisation
and the measurement delay, as ``ctrl_step_q`` runs on a rig) — with the parametric plant
``plant_step_p`` at every point of the envelope (plants × noise multiples), on the compiled
runner of :mod:`pjnn_sym.runner`, and checks the requirements (:mod:`pjnn_sym.requirements`):

- the HONN's offline fits: held-out relative RMS at most ``fit``;
- at every point, the probability that a path fails (falls, or leaves ``limits.position``
  when ``travel``), as its one-sided Clopper–Pearson 95 % upper bound, at most ``fall``;
- at every point, the 95th percentile of the passive joint's RMS over the window at most
  ``rms``, and each actuated joint's peak effort at most ``effort`` (where required).

The plan's joint limits are checked by the build (a plan that leaves them is refused there).
The certificate records what ran (the C file's SHA-256, the functions, the compiler flags, the
measurement), the envelope, every point's figures and the worst point. The increments are
the runner's counter-based ones, so a certificate is reproducible to the last bit on a given
machine.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from dataclasses import dataclass

import numpy as np

from .campaign import CampaignSpec, clopper_pearson_upper, run_chunk, setup
from .errors import ValidationError
from .requirements import DEFAULT_HORIZON, paths_for, quantile_upper_bound
from .stages import Build


def _round(value: float) -> float | None:
    return None if value is None or not np.isfinite(value) else float(f"{value:.4g}")


@dataclass(frozen=True)
class Certificate:
    """The result of :func:`certify`: ``passed``, the failed requirements (one message each,
    naming the requirement, the measured value and the point) and the record of the manifest
    (:meth:`as_dict`)."""

    passed: bool
    failures: tuple
    record: dict

    def as_dict(self) -> dict:
        return dict(self.record)




def horizon_and_window(b: Build) -> tuple[float, tuple[float, float]]:
    """The requirements' horizon (default :data:`DEFAULT_HORIZON`) and window (default a quarter
    to 0.9 of the horizon)."""
    req = b.design.requirements
    horizon = req.horizon if req.horizon is not None else DEFAULT_HORIZON
    window = req.window if req.window is not None else (0.25 * horizon, 0.9 * horizon)
    if window[1] > horizon:
        raise ValidationError("requirements.window", f"{list(window)} ends after the horizon "
                              f"{horizon:g} s", "a window inside the horizon")
    return horizon, (float(window[0]), float(window[1]))


def measurement_of(b: Build):
    """What the certified controller sees: the design's encoders and estimator where declared
    and wanted (``envelope.sensing``), and ``envelope.delay`` periods of delay."""
    from .runner import Measurement

    env = b.design.envelope
    if env.sensing and b.estimator is not None:
        return Measurement(tuple(b.estimator.sensing.resolution), env.delay, True)
    return Measurement((), env.delay, False)


# the Python behind the figures (the envelope's plants, the runs, the failure criteria): an edit
# of any of them invalidates every certificate
CERTIFY_MODULES = ("certify.py", "campaign.py", "requirements.py", "runner.py", "study.py")


def certificate_key(b: Build, folder) -> str:
    """SHA-256 of everything a certificate depends on: the generated C (controller, plant,
    estimator; the API's start), the runner and its flags, the requirements, the envelope, the
    limits, the target and the plan's start. A certificate with this key holds for ``b``."""
    from importlib import resources

    from .runner import CFLAGS

    name = b.design.name
    design = b.design
    digest = hashlib.sha256()
    package = resources.files("pjnn_sym")
    code = [package.joinpath("templates", "runner.c").read_bytes()] + [
        package.joinpath(module).read_bytes() for module in CERTIFY_MODULES]
    for part in (folder.files[f"{name}.c"], folder.files[f"{name}_api.c"], *code):
        digest.update(hashlib.sha256(part).digest())
    measurement = measurement_of(b)
    inputs = {"flags": list(CFLAGS), "requirements": design.requirements.as_dict(),
              "rig": design.envelope.rig.as_dict(),
              "envelope": design.envelope.as_dict(), "limits": design.limits.as_dict(),
              "target": design.reference.target.text, "t0": design.reference.weights.t0,
              "q0": list(b.plan.q0), "dq0": [float(v) for v in b.plan.dq0],
              "estimator": b.estimator is not None,
              "measurement": [list(measurement.resolution), measurement.delay,
                              measurement.estimator],
              "noise": list(design.controller.noise), "dt": design.controller.dt}
    digest.update(json.dumps(inputs, sort_keys=True).encode())
    return digest.hexdigest()


def certify(b: Build, folder=None, progress: bool = False, engine: str | None = None,
            workers: int | None = None) -> Certificate:
    """Certify the build ``b`` (a design with a controller) on its envelope.

    Parameters
    ----------
    folder : codegen.GeneratedFolder, optional
        The generated folder whose C is run (default ``codegen.generate(b)``).
    engine : {"threads", "serial", "local"}, optional
        Where the paths run: threads of this process, one per core (the default: the runner's C
        releases the GIL and has no writable globals), this thread, or a Dask LocalCluster
        (which, like any process pool, needs the calling script guarded by
        ``if __name__ == "__main__":``). The figures do not depend on it.
    workers : int, optional
        Threads or local workers (default one per core).
    """
    from . import codegen, runner

    if b.control is None:
        raise ValidationError("design.controller", "is missing", "a design with a controller "
                              "(there is nothing deployable to certify without one)")
    design = b.design
    req, env = design.requirements, design.envelope
    failures = []
    fits = {key: fit.relative() for key, fit in b.controller.fits.items()}
    for key, value in fits.items():
        if not value <= req.fit:
            what = "the ideal gains" if key == "gains" else "v*"
            failures.append(f"requirement fit: the HONN fit of {what} has a held-out relative "
                            f"RMS of {value:.3g}, more than {req.fit:g}")
    horizon, window = horizon_and_window(b)
    paths = env.paths if env.paths is not None else paths_for(req.fall)
    folder = folder if folder is not None else codegen.generate(b)
    if failures:  # a poor fit is not the controller that was designed: no closed loop
        record = {"passed": False, "key": certificate_key(b, folder), "failures": failures,
                  "requirements": dict(req.as_dict(), horizon=horizon, window=list(window)),
                  "envelope": dict(env.as_dict(), paths=paths), "paths": 0,
                  "fits": {key: _round(v) for key, v in fits.items()},
                  "closed_loop": "not run: the HONN fit fails its requirement"}
        return Certificate(False, tuple(failures), record)
    spec = CampaignSpec(paths=paths, mismatch=env.mismatch, noise_scale=env.noise_scale,
                        seed=env.seed, t_end=horizon, window=window, fall_angle=req.fall_angle,
                        start=env.start, rig=env.rig)
    s = setup(b, spec)
    measurement = measurement_of(b)
    prog = runner.artefact_program(folder, b, measurement)
    name = design.name
    limits = design.limits.position
    units_b = "rad" if design.robot.links[-1].is_revolute else "m"
    results = _run(prog, s, spec, engine, workers, progress, name)
    points = []
    for point, mismatch, scale in spec.points():
        result = results[point]
        metrics = result["metrics"]
        fell, left, failed = _failed(result, limits, req.travel)
        bound = clopper_pearson_upper(int(failed.sum()), paths)
        stood = ~fell
        rms = metrics[stood, 2]
        rms_p95 = float(np.percentile(rms, 95)) if rms.size else float("nan")
        # the bound of the p95 over every path, a fallen one counting as an infinite RMS
        rms_bound, _ = quantile_upper_bound(np.where(stood, metrics[:, 2], np.inf))
        peak = result["peak"][stood].max(axis=0) if stood.any() else \
            np.full(b.dynamics.n - 1, np.nan)
        where = f"at plant {mismatch!r}, noise ×{scale:g}"
        if not bound <= req.fall:
            failures.append(
                f"requirement fall: P(a path fails) <= {req.fall:g} at 95 %; {int(failed.sum())} "
                f"of {paths} paths failed ({int(fell.sum())} fell, {int(left.sum())} left "
                f"limits.position), bound {bound:.3g}, {where}")
        if req.rms is not None and not rms_bound <= req.rms:
            failures.append(f"requirement rms: the 95th percentile of the passive joint's RMS "
                            f"over {list(window)} s is at most {rms_bound:.3g} {units_b} at 95 % "
                            f"confidence (sample p95 {rms_p95:.3g}), more than {req.rms:g}, "
                            f"{where}")
        if req.effort is not None:
            for j, (value, limit) in enumerate(zip(peak, req.effort)):
                if not value <= limit:
                    joint = design.robot.joint_names[j]
                    failures.append(f"requirement effort: joint {joint!r} peaks at {value:.3g}, "
                                    f"more than {limit:g}, {where}")
        points.append({"mismatch": mismatch, "noise_scale": scale, "paths": paths,
                       "fell": int(fell.sum()), "left_limits": int(left.sum()),
                       "failed": int(failed.sum()), "fail_bound": _round(bound),
                       "rms_p50": _round(float(np.percentile(rms, 50)) if rms.size else np.nan),
                       "rms_p95": _round(rms_p95),
                       "rms_p95_bound": _round(rms_bound) if np.isfinite(rms_bound) else None,
                       "peak_effort": [_round(v) for v in peak],
                       "travel": [[_round(float(np.nanmin(result["min"][:, j]))),
                                   _round(float(np.nanmax(result["max"][:, j])))]
                                  for j in range(b.dynamics.n - 1)]})
    long_run = _long_run(prog, b, spec, engine, workers, progress, results, failures)
    worst = max(range(len(points)), key=lambda k: (points[k]["fail_bound"],
                                                   points[k]["rms_p95"] or 0.0))
    c_file = folder.files[f"{name}.c"]
    functions = [f"{name}_controller_step", f"{name}_plant_step_p"]
    if measurement.estimator:
        functions.insert(0, f"{name}_estimator_step")
    record = {
        "passed": not failures,
        "key": certificate_key(b, folder),
        "failures": failures,
        "artefact": {"file": f"{name}.c", "sha256": hashlib.sha256(c_file).hexdigest(),
                     "precision": "double (casadi_real = double); a float build is not certified",
                     "functions": functions, "compiler": "gcc " + " ".join(runner.CFLAGS),
                     "host_flags": "-mavx added on an x86-64 CPU with AVX (the same values, "
                                   "tests/test_runner.py)",
                     "runner": "pjnn_sym/templates/runner.c"},
        "measurement": {"resolution": list(measurement.resolution) or None,
                        "velocity": "estimator_step (as ctrl_step_q)" if measurement.estimator
                        else "exact", "delay_periods": measurement.delay},
        "requirements": dict(req.as_dict(), horizon=horizon, window=list(window)),
        "envelope": dict(env.as_dict(), paths=paths),
        "rig": env.rig.describe(design.robot),
        "margins": margins(prog, b, spec, engine, workers),
        "long_run": long_run,
        "paths": paths * len(points),
        "fail_bound": points[worst]["fail_bound"],
        "worst_point": points[worst],
        "fits": {key: _round(v) for key, v in fits.items()},
        "plan_within_limits": True,  # the build refuses a plan that leaves limits.position
        "points": points,
    }
    return Certificate(not failures, tuple(failures), record)


def _failed(result: dict, limits: tuple | None, travel: bool):
    """Per path of one point's ``result``: fell (the pole passed ``fall_angle``), left
    ``limits.position`` (or its travel is not finite), and failed (fell, or left with
    ``travel``)."""
    fell = result["metrics"][:, 0] > 0.5
    left = np.zeros(fell.size, dtype=bool)
    for j, bounds in enumerate(limits or ()):
        if bounds is not None:
            lo, hi = result["min"][:, j], result["max"][:, j]
            left |= (lo < bounds[0]) | (hi > bounds[1]) | ~np.isfinite(lo) | ~np.isfinite(hi)
    return fell, left, fell | (left if travel else False)


LAST_MINUTE = 60.0  # s: the long run's RMS window ends its paths


def _long_run(prog, b: Build, spec: CampaignSpec, engine, workers, progress: bool,
              short: dict, failures: list) -> dict:
    """The long run: the first ``requirements.long_paths`` paths of every point (at most the
    point's), continued to ``long_horizon`` s (the same seed and path numbers, so the same
    increments: their first ``horizon`` seconds are the certificate's paths of ``short``). Every
    path must stand and stay on its travel, and its passive joint's RMS over the last minute
    (from the certificate window's end where the run is shorter) must stay within
    ``requirements.rms``. Appends to ``failures``; returns the record, with each point's median
    of that RMS beside the same paths' median over the certificate window."""
    req = b.design.requirements
    n, horizon = min(req.long_paths, spec.paths), req.long_horizon
    if n == 0:
        return {"paths": 0, "horizon": horizon, "note": "not run (requirements.long_paths = 0)"}
    window = (max(horizon - LAST_MINUTE, spec.window[1]), horizon)
    long_spec = dataclasses.replace(spec, paths=n, t_end=horizon, window=window)
    results = _run(prog, setup(b, long_spec), long_spec, engine, workers, progress,
                   f"{b.design.name} long run")
    limits = b.design.limits.position
    out, ratios = [], []
    for point, mismatch, scale in long_spec.points():
        result = results[point]
        fell, left, failed = _failed(result, limits, req.travel)
        rms = result["metrics"][~fell, 2]
        # the same paths over the certificate's window (those that stood through the long run)
        first = short[point]["metrics"][:n][~fell, 2]
        rms_max = float(rms.max()) if rms.size else float("nan")
        where = f"at plant {mismatch!r}, noise ×{scale:g}"
        if failed.any():
            failures.append(f"requirement long run: {int(failed.sum())} of {n} paths of "
                            f"{horizon:g} s failed ({int(fell.sum())} fell, {int(left.sum())} "
                            f"left limits.position), {where}")
        if req.rms is not None and rms.size and not rms_max <= req.rms:
            failures.append(f"requirement long run rms: the passive joint's RMS over "
                            f"{list(window)} s reaches {rms_max:.3g}, more than {req.rms:g}, "
                            f"{where}")
        late = float(np.median(rms)) if rms.size else float("nan")
        early = float(np.median(first)) if first.size else float("nan")
        if np.isfinite(late) and early > 0.0:
            ratios.append(late / early)
        out.append({"mismatch": mismatch, "noise_scale": scale, "paths": n,
                    "failed": int(failed.sum()), "fell": int(fell.sum()),
                    "left_limits": int(left.sum()), "rms_p50": _round(late),
                    "rms_max": _round(rms_max), "rms_p50_window": _round(early),
                    "travel": [[_round(float(np.nanmin(result["min"][:, j]))),
                                _round(float(np.nanmax(result["max"][:, j])))]
                               for j in range(b.dynamics.n - 1)]})
    return {"paths": n, "horizon": horizon, "window": list(window), "points": out,
            "failed": sum(p["failed"] for p in out),
            "rms_max": _round(max((p["rms_max"] for p in out if p["rms_max"] is not None),
                                  default=np.nan)),
            "last_minute_over_window": _round(max(ratios)) if ratios else None}


MARGIN_PATHS = 20  # paths per probe of a margin search
MARGIN_HORIZON = 20.0  # s of each probe (or the certificate's horizon if shorter)
LAG_RESOLUTION = 1e-3  # s: the lag margin's bisection stops at this width
MAX_MARGIN_LAG = 0.5  # s: the search gives up beyond (a margin at least this large)


def margins(prog, b: Build, spec: CampaignSpec, engine, workers) -> dict:
    """The lag margin and the delay margin of the certified loop: on the nominal plant at the
    design's noise, on the envelope's rig, the largest actuator time constant (the rig's on
    every actuated joint scaled together; from its value, or 1 ms where it is 0) and the largest
    measurement delay at which all :data:`MARGIN_PATHS` paths stand and stay within their
    limits (a doubling search, then bisection). Measurements, not requirements: what the
    certificate's rig can grow to before the loop fails."""
    import dataclasses

    from .rig import ideal_rig
    from .runner import MAX_DELAY

    rig = spec.rig if spec.rig is not None else ideal_rig(b.design.robot, prog.delay)
    base = dataclasses.replace(spec, paths=MARGIN_PATHS, mismatch=("nominal",),
                               noise_scale=(1.0,), t_end=min(spec.t_end, MARGIN_HORIZON),
                               window=(0.0, min(spec.t_end, MARGIN_HORIZON)))

    def stands(changed) -> bool:
        trial = dataclasses.replace(base, rig=changed)
        s = setup(b, trial)
        result = _run(prog, s, trial, engine, workers, False, b.design.name)[0]
        fell = result["metrics"][:, 0] > 0.5
        left = np.zeros(MARGIN_PATHS, dtype=bool)
        for j, bounds in enumerate(b.design.limits.position or ()):
            if bounds is not None:
                left |= (result["min"][:, j] < bounds[0]) | (result["max"][:, j] > bounds[1])
        return not (fell | left).any()

    def search(value_of, start: float, first: float, top: float, resolution: float,
               integer: bool) -> tuple[float, float | None]:
        """Largest ``x`` with ``stands(value_of(x))``: from ``start``, doubling (from ``first``
        where ``start`` is 0) up to ``top``, then bisecting to ``resolution``; with the first
        failing ``x`` (None: it stood up to ``top``)."""
        good = start
        if not stands(value_of(good)):
            return float("nan"), good
        trial, bad = (2.0 * start if start > 0 else first), None
        while trial <= top:
            if not stands(value_of(trial)):
                bad = trial
                break
            good, trial = trial, 2.0 * trial
        while bad is not None and bad - good > resolution:
            middle = float(int(0.5 * (good + bad))) if integer else 0.5 * (good + bad)
            if middle <= good:
                break
            if stands(value_of(middle)):
                good = middle
            else:
                bad = middle
        return good, bad

    lags = np.array(rig.lag)
    shape = lags / lags.max() if lags.max() > 0 else np.ones_like(lags)
    lag, lag_fails = search(lambda T: dataclasses.replace(rig, lag=tuple(shape * T)),
                            float(lags.max()), LAG_RESOLUTION, MAX_MARGIN_LAG, LAG_RESOLUTION,
                            False)
    delay, delay_fails = float("nan"), None
    if prog.sensed:  # a runner without a measurement model has no delay to grow
        delay, delay_fails = search(lambda d: dataclasses.replace(rig, delay=int(d)),
                                    float(rig.delay), 1.0, float(MAX_DELAY), 1.0, True)
    dt = b.design.controller.dt
    return {"plant": "nominal", "noise_scale": 1.0, "paths": MARGIN_PATHS,
            "horizon": base.t_end,
            "lag_s": _round(lag), "lag_fails_s": None if lag_fails is None else _round(lag_fails),
            "delay_periods": None if not np.isfinite(delay) else int(delay),
            "delay_fails_periods": None if delay_fails is None else int(delay_fails),
            "delay_s": None if not np.isfinite(delay) else _round(delay * dt),
            "rule": "the largest value at which all paths stand within their limits, the rest of "
                    "the rig as certified (the lag scales every actuated joint's together)"}


THREAD_STACK = 64 * 2 ** 20  # bytes per certify thread


def _run(prog, s, spec: CampaignSpec, engine: str | None, workers: int | None,
         progress: bool, name: str) -> dict:
    """Every point's paths, in chunks, by ``engine``; the results joined per point."""
    from .campaign import _run_dask
    from .runner import load

    load(prog)  # compile once here (threads share it; local workers find it in the cache)
    engine = engine or "threads"
    if engine not in ("threads", "serial", "local"):
        raise ValidationError("engine", f"{engine!r}", "'threads', 'serial' or 'local'")
    # chunks of at most 64 paths, and at least one per worker where a point has few paths (a
    # margin probe's 20 paths run on every core); a path is the same in any chunk
    lanes = 1 if engine == "serial" else (workers or os.cpu_count() or 1)
    chunk = max(1, min(64, -(-spec.paths // lanes)))
    todo = [(point, first, min(chunk, spec.paths - first)) for point, _, _ in spec.points()
            for first in range(0, spec.paths, chunk)]
    parts: dict = {}
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=sum(count for _, _, count in todo), desc=f"certify {name}",
                   unit="path", leave=False)

    def keep(result: dict) -> None:
        parts.setdefault(result["point"], []).append(result)
        if bar is not None:
            bar.update(result["metrics"].shape[0])

    try:
        if engine == "serial":
            for point, first, count in todo:
                keep(run_chunk(prog, s, point, first, count))
        elif engine == "threads":
            from concurrent.futures import ThreadPoolExecutor, as_completed

            import threading

            # the runner keeps the generated functions' work arrays on its stack (half a MiB
            # for the rail arm): give the threads room where the platform's default is small
            previous = threading.stack_size(THREAD_STACK)
            try:
                with ThreadPoolExecutor(max_workers=workers or os.cpu_count() or 1) as pool:
                    futures = [pool.submit(run_chunk, prog, s, *task) for task in todo]
                    for future in as_completed(futures):
                        keep(future.result())
            finally:
                threading.stack_size(previous)
        else:
            _run_dask(prog, s, todo, keep, "local", None, workers)
    finally:
        if bar is not None:
            bar.close()
    joined = {}
    for point, chunks in parts.items():
        chunks.sort(key=lambda r: r["first"])
        joined[point] = {key: np.concatenate([c[key] for c in chunks])
                         for key in ("metrics", "min", "max", "peak")}
    return joined
