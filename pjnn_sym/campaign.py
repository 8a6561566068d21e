"""Monte Carlo campaigns: the compiled closed loop over a grid of plants × noise levels.

A campaign runs the design's generated controller — the C of its generated folder, compiled —
on every point of the grid *mismatch specs × noise multiples*, ``paths`` paths per point, and
keeps one row of metrics per path (never a trajectory). The work is cut into chunks of paths;
each chunk is one task of a Dask cluster (a ``LocalCluster`` with one worker process per core by
default, or an existing cluster's scheduler), or runs in this process (``engine="serial"``).

Reproducibility. Path ``i`` of every point draws its increments from ``(seed, i)`` alone
(:mod:`pjnn_sym.runner`), so a row does not depend on the chunk it ran in, the worker, or the
engine, and every point sees the same noise paths (common random numbers across the grid).
Each finished chunk is written at once (atomically) under ``DIR/chunks/``; a campaign restarted
with the same arguments loads them and runs only what is missing, and its ``paths.parquet`` is
the one an uninterrupted run writes, row for row.

Per path: ``fell`` (``|q_b| >= fall_angle`` or a non-finite ``q_b`` at some sample; the path
stops there), ``fell_at`` (s, NaN if it stood), ``rms`` (passive-joint tracking RMS over the
window, rad or m; NaN if it fell), ``peak_effort`` (largest ``|τ_a|``), ``peak_qb`` (largest
``|q_b|``), the travel of each actuated joint (``travel_min``, ``travel_max``) and
``left_limits`` (some joint left its ``limits.position``).
"""

from __future__ import annotations

import json
import math
import os
import re
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from . import validate
from .dynamics import plant_parameters
from .rig import Rig, ideal_rig
from .sde import FRICTION_SPEED, rig_vector
from .errors import ValidationError
from .plan import rig_start
from .study import check_horizon, parse_mismatch, perturbed_robot
from .stages import Build

ENGINES = ("local", "dask", "serial")
MAX_PATHS = 10 ** 8  # per point
DEFAULT_CHUNK = 256  # paths per task
NOMINAL = "nominal"
_CHUNK_FILE = re.compile(r"point(\d+)_paths(\d+)-(\d+)\.parquet")


def clopper_pearson_upper(falls: int, paths: int, level: float = 0.95) -> float:
    """One-sided upper confidence bound of a fall probability from ``falls`` in ``paths``
    (exact binomial, Clopper–Pearson): ``Beta⁻¹(level; falls + 1, paths - falls)``, 1 if every
    path fell."""
    from scipy import stats

    return 1.0 if falls >= paths else float(stats.beta.ppf(level, falls + 1, paths - falls))


@dataclass(frozen=True)
class CampaignSpec:
    """What a campaign runs; equal specs give equal ``paths.parquet`` files.

    Attributes
    ----------
    paths : int
        Paths per grid point.
    mismatch : tuple of str
        Plant specs in the language of ``pjnn-sym simulate --mismatch`` (``"nominal"`` or ``""``:
        the design's robot).
    noise_scale : tuple of float
        Multiples of the design's noise gains.
    seed : int
        The campaign's seed (the increments of path ``i`` depend on ``(seed, i)`` only).
    t_end : float
        Horizon in seconds after the design's ``t0``.
    window : (float, float)
        RMS window, seconds after ``t0``.
    fall_angle : float
        ``|q_b|`` (rad or m) at which a path has fallen.
    start : float
        Initial passive-joint position (the actuated joints start at rest on the plan).
    rig : pjnn_sym.rig.Rig, optional
        Actuator lag, joint friction, measurement delay and jitter of every point (default:
        none of them, and the program's own measurement delay).
    """

    paths: int
    mismatch: tuple = (NOMINAL,)
    noise_scale: tuple = (1.0,)
    seed: int = 0
    t_end: float = 20.0
    window: tuple = (5.0, 18.0)
    fall_angle: float = 0.5
    start: float = 0.0
    rig: Rig | None = None

    def __post_init__(self) -> None:
        if isinstance(self.paths, bool) or not isinstance(self.paths, (int, np.integer)) \
                or not 1 <= self.paths <= MAX_PATHS:
            raise ValidationError("--paths", f"{self.paths!r}", f"an integer in [1, {MAX_PATHS}]")
        object.__setattr__(self, "paths", int(self.paths))
        if not self.mismatch:
            raise ValidationError("--mismatch", "is empty", "one or more plant specs")
        object.__setattr__(self, "mismatch", tuple(
            NOMINAL if not str(m).strip() else str(m).strip() for m in self.mismatch))
        if len(set(self.mismatch)) != len(self.mismatch):
            raise ValidationError("--mismatch", f"{list(self.mismatch)} repeats a spec",
                                  "distinct plant specs")
        scales = tuple(validate.check_real("--noise-scale", s) for s in self.noise_scale)
        if not scales or any(s < 0 for s in scales) or len(set(scales)) != len(scales):
            raise ValidationError("--noise-scale", f"{list(self.noise_scale)}",
                                  "distinct multiples >= 0 of the design's noise gains")
        object.__setattr__(self, "noise_scale", scales)
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) \
                or not 0 <= self.seed < 2 ** 63:
            raise ValidationError("--seed", f"{self.seed!r}", "an integer in [0, 2^63)")
        object.__setattr__(self, "seed", int(self.seed))
        validate.check_positive("--t-end", self.t_end, "s")
        lo, hi = (validate.check_real("window", v) for v in self.window)
        if not 0.0 <= lo < hi <= self.t_end:
            raise ValidationError("--window", f"{self.window!r}",
                                  f"0 <= start < end <= t_end = {self.t_end} s")
        object.__setattr__(self, "window", (lo, hi))
        validate.check_positive("--fall-angle", self.fall_angle)
        if not abs(validate.check_real("--start", self.start)) < self.fall_angle:
            raise ValidationError("--start", f"{self.start!r}",
                                  f"a passive-joint start with |q_b| < {self.fall_angle}")

    def points(self) -> list[tuple[int, str, float]]:
        """``(point, mismatch, noise_scale)`` of the grid, mismatch-major."""
        return [(a * len(self.noise_scale) + b, m, s) for a, m in enumerate(self.mismatch)
                for b, s in enumerate(self.noise_scale)]


@dataclass(frozen=True)
class Setup:
    """Everything a worker needs besides the program: one per campaign (plain arrays)."""

    x0: np.ndarray  # (nx,) the start of every path
    xc0: np.ndarray
    q_bd: np.ndarray  # (steps + 1,)
    t0: float
    dt: float
    steps: int
    window: tuple  # sample indices, inclusive
    fall_angle: float
    seed: int
    noise: np.ndarray  # the design's noise gains (the plant's Σ); scales multiply dW
    parameters: dict  # point -> p (physical parameters, then the rig's friction and step scale)
    scales: dict  # point -> noise multiple
    lag: tuple = ()  # s per actuated joint (empty: none)
    delay: int | None = None  # None: the program's
    jitter: float = 0.0


def columns(b: Build) -> tuple[str, ...]:
    """The column names of ``paths.parquet`` for the build ``b``."""
    names = b.design.robot.joint_names
    n_a = len(names) - 1
    travel = ["travel_min", "travel_max"] if n_a == 1 else \
        [f"travel_{end}_{j}" for end in ("min", "max") for j in names[:-1]]
    return ("point", "mismatch", "noise_scale", "path", "fell", "fell_at", "rms", "peak_effort",
            "peak_qb", *travel, "left_limits")


def check_friction(b: Build, rig: Rig) -> None:
    """Refuse a Coulomb friction the plant's explicit step cannot integrate near rest: its
    slope ``τ_c / v_s`` at ``q̇ = 0`` makes the step unstable where ``h τ_c (M⁻¹)_jj / v_s > 2``
    (``h`` the longest jittered period, ``M`` at the plan's start); it would chatter instead of
    sticking."""
    dt = b.design.controller.dt * (1.0 + rig.jitter)
    M = np.array(b.dynamics.function("M")(b.plan.q0))
    inverse = np.diag(np.linalg.inv(M))
    for j, (coulomb, m_inv) in enumerate(zip(rig.coulomb, inverse)):
        ratio = dt * coulomb * m_inv / FRICTION_SPEED
        if ratio > 2.0:
            joint = b.design.robot.joint_names[j]
            raise ValidationError(f"envelope.coulomb[{j}] ({joint})", f"{coulomb:g} makes the "
                                  f"plant's step unstable near rest (dt τ_c (M⁻¹)_jj / v_s = "
                                  f"{ratio:.3g} > 2, v_s = {FRICTION_SPEED:g})",
                                  f"a Coulomb friction up to {2.0 * FRICTION_SPEED / (dt * m_inv):.3g} "
                                  "on this joint at this period")


def setup(b: Build, spec: CampaignSpec) -> Setup:
    """The campaign's start, target samples, window and the plant parameters of each point."""
    if b.control is None:
        raise ValidationError("design.controller", "is missing",
                              "a design with controller= (a campaign runs its controller)")
    weights = b.design.reference.weights
    check_horizon(spec.t_end)
    dt = b.design.controller.dt
    steps = int(round(spec.t_end / dt))
    t0 = weights.t0
    t = t0 + dt * np.arange(steps + 1)
    target = b.design.reference.target.function()
    q_bd = np.array(target.map(steps + 1)(t.reshape(1, -1))[0]).ravel()
    lo, hi = spec.window
    inside = np.nonzero((t - t[0] >= lo) & (t - t[0] <= hi))[0]  # as the study's window
    if inside.size == 0:
        raise ValidationError("window", f"[{lo:g}, {hi:g}] s holds no sample at dt = {dt:g} s",
                              "a window at least one control period long")
    x0 = rig_start(b.plan, b.design.reference.dq0)
    x0[b.dynamics.n - 1] = spec.start
    robot = b.design.robot
    rig = spec.rig if spec.rig is not None else ideal_rig(robot)
    check_friction(b, rig)
    parameters, scales = {}, {}
    for point, mismatch, scale in spec.points():
        changes = () if mismatch == NOMINAL else parse_mismatch(mismatch, robot)
        parameters[point] = np.concatenate([plant_parameters(perturbed_robot(robot, changes)),
                                            rig_vector(rig.viscous, rig.coulomb)])
        scales[point] = scale
    return Setup(x0, np.asarray(b.controller.start_state(x0), dtype=float).ravel(), q_bd, t0, dt,
                 steps, (int(inside[0]), int(inside[-1])), spec.fall_angle, int(spec.seed),
                 np.asarray(b.design.controller.noise, dtype=float), parameters, scales,
                 rig.lag, None if spec.rig is None else rig.delay, rig.jitter)


def run_chunk(prog, s: Setup, point: int, first: int, count: int) -> dict:
    """Paths ``first … first + count - 1`` of grid point ``point``: the metrics as columns
    (the task a worker runs; the program compiles once per machine)."""
    from .runner import run_block

    block = run_block(prog, np.tile(s.x0, (count, 1)), s.xc0, s.parameters[point], seed=s.seed,
                      first_path=first, steps=s.steps, t0=s.t0, dt=s.dt, q_bd=s.q_bd,
                      window=s.window, fall_angle=s.fall_angle,
                      scale=np.full(s.x0.size // 2, s.scales[point]), lag=s.lag or None,
                      delay=s.delay, jitter=s.jitter)
    lo, hi = block.travel()
    return {"point": point, "first": first, "metrics": block.metrics, "min": lo, "max": hi,
            "peak": block.peak_effort()}


def _table(b: Build, spec: CampaignSpec, result: dict):
    """One chunk's rows as a pyarrow Table of :func:`columns`."""
    import pyarrow as pa

    point, first, metrics = result["point"], result["first"], result["metrics"]
    count = metrics.shape[0]
    _, mismatch, scale = spec.points()[point]
    n = b.dynamics.n
    lo, hi = result["min"], result["max"]
    left = np.zeros(count, dtype=bool)
    limits = b.design.limits.position
    for j, bounds in enumerate(limits or ()):
        if bounds is not None:
            left |= (lo[:, j] < bounds[0]) | (hi[:, j] > bounds[1]) | ~np.isfinite(lo[:, j]) \
                | ~np.isfinite(hi[:, j])
    data = {"point": np.full(count, point, dtype=np.int64), "mismatch": [mismatch] * count,
            "noise_scale": np.full(count, scale), "path": first + np.arange(count, dtype=np.int64),
            "fell": metrics[:, 0] > 0.5, "fell_at": metrics[:, 1], "rms": metrics[:, 2],
            "peak_effort": metrics[:, 3], "peak_qb": metrics[:, 4]}
    names = columns(b)
    travel = [c for c in names if c.startswith("travel_")]
    for k, name in enumerate(travel):
        j = k % (n - 1)
        data[name] = lo[:, j] if k < n - 1 else hi[:, j]
    data["left_limits"] = left
    return pa.table({name: data[name] for name in names})


def _chunks(spec: CampaignSpec, chunk: int, done: dict) -> list[tuple[int, int, int]]:
    """``(point, first, count)`` of every path range not in ``done`` (point -> covered set)."""
    todo = []
    for point, _, _ in spec.points():
        covered = done.get(point, np.zeros(spec.paths, dtype=bool))
        k = 0
        while k < spec.paths:
            if covered[k]:
                k += 1
                continue
            end = k
            while end < spec.paths and not covered[end] and end - k < chunk:
                end += 1
            todo.append((point, k, end - k))
            k = end
    return todo


def _spec_record(spec: CampaignSpec, b: Build, prog) -> dict:
    return {"design": b.design.name, "program": prog.key, "spec": asdict(spec),
            "columns": list(columns(b))}


def check_out(out: Path) -> None:
    """Refuse a campaign folder that is a file, or a non-empty folder without a campaign (before
    any work; :func:`_prepare` then compares the campaign it holds)."""
    if out.exists() and not out.is_dir():
        raise ValidationError("--out", f"{out} is a file", "a folder (new, or this campaign's)")
    if out.is_dir() and not (out / "campaign.json").is_file() and any(out.iterdir()):
        raise ValidationError("--out", f"{out} is not empty and holds no campaign",
                              "a new or empty folder, or a campaign's folder to resume it")
    meta = out / "campaign.json"
    if meta.is_file():
        try:
            previous = json.loads(meta.read_text())
        except (OSError, UnicodeDecodeError, ValueError) as error:
            raise ValidationError("--out", f"{meta} is not a campaign record ({error})",
                                  "a folder this command wrote, or a new one") from None
        if not isinstance(previous, dict) or not isinstance(previous.get("spec"), dict):
            raise ValidationError("--out", f"{meta} is not a campaign record",
                                  "a folder this command wrote, or a new one")


def _prepare(out: Path, record: dict) -> tuple[dict, list]:
    """Create ``out`` or check that it holds the same campaign; the chunks already done."""
    import pyarrow.parquet as pq

    chunks = out / "chunks"
    meta = out / "campaign.json"
    check_out(out)
    if meta.exists():
        previous = json.loads(meta.read_text())
        mine = json.loads(json.dumps(record))
        for key in ("design", "program", "spec", "columns"):
            if previous.get(key) != mine[key]:
                detail = key
                if key == "spec":
                    detail = ", ".join(f"{k}: {previous['spec'].get(k)!r} there, {v!r} here"
                                       for k, v in mine["spec"].items()
                                       if previous["spec"].get(k) != v)
                raise ValidationError("--out", f"{out} holds another campaign ({detail})",
                                      "the same arguments to resume it, or another --out")
    text = (json.dumps(record, indent=1) + "\n").encode()  # before anything is created
    chunks.mkdir(parents=True, exist_ok=True)
    if not meta.exists():
        _write_atomically(meta, text)
    tables = []
    done: dict = {}
    paths = record["spec"]["paths"]
    for path in sorted(chunks.iterdir()):
        match = _CHUNK_FILE.fullmatch(path.name)
        if not match:  # a writer's staging file: never complete, remove it
            path.unlink()
            continue
        point, first, end = (int(g) for g in match.groups())
        table = pq.read_table(path)
        covered = done.setdefault(point, np.zeros(paths, dtype=bool))
        if table.num_rows != end - first or covered[first:end].any():
            raise ValidationError("--out", f"chunk {path.name} does not match its name or "
                                  "overlaps another", "a campaign folder written by pjnn-sym")
        covered[first:end] = True
        tables.append(table)
    return done, tables


def _write_atomically(path: Path, data: bytes) -> None:
    staged = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    staged.write_bytes(data)
    os.replace(staged, path)


def _write_table(path: Path, table) -> None:
    import pyarrow.parquet as pq

    staged = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    pq.write_table(table, staged)
    os.replace(staged, path)


@dataclass(frozen=True)
class CampaignResult:
    out: Path
    table: object  # pyarrow.Table, sorted by (point, path)
    ran: int  # paths run by this call (the rest were resumed from chunks)
    seconds: float = 0.0  # running the chunks (a cluster's start-up excluded)
    steps: int = 0  # periods per path


def run_campaign(b: Build, spec: CampaignSpec, out, engine: str = "local", scheduler: str | None = None,
                 workers: int | None = None, chunk: int = DEFAULT_CHUNK, progress: bool = True,
                 prog=None) -> CampaignResult:
    """Run (or resume) the campaign ``spec`` of the build ``b`` into the folder ``out``.

    Parameters
    ----------
    engine : {"local", "dask", "serial"}
        ``local``: a Dask ``LocalCluster`` of ``workers`` processes (default: one per core);
        ``dask``: the cluster at ``scheduler``; ``serial``: this process, no Dask.
    chunk : int
        Paths per task (results do not depend on it).
    prog : runner.Program, optional
        The program to run (default: the runner around the design's generated C).
    """
    from . import codegen, runner

    check_engine(engine, scheduler, workers, chunk)
    out = Path(out)
    s = setup(b, spec)  # validates everything before anything is written
    if prog is None:
        prog = runner.artefact_program(codegen.generate(b), b)
    if spec.rig is not None and spec.rig.delay and not prog.sensed:
        raise ValidationError("rig.delay", f"{spec.rig.delay} periods on a program without a "
                              "measurement", "0, or a program built with a runner.Measurement "
                              "(as certify's)")
    runner.load(prog)  # compile here first: a broken program fails before the cluster starts
    return _run_prepared(b, spec, out, prog, s, engine, scheduler, workers, chunk, progress)


def check_engine(engine: str, scheduler: str | None, workers: int | None, chunk: int) -> None:
    """Refuse an engine, scheduler, worker count or chunk size (named after its flag)."""
    if engine not in ENGINES:
        raise ValidationError("--engine", f"{engine!r}", f"one of {ENGINES}")
    if (scheduler is not None) != (engine == "dask"):
        raise ValidationError("--scheduler", f"{scheduler!r} with engine {engine!r}",
                              "an address with --engine dask (and only then)")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1 or engine != "local"):
        raise ValidationError("--workers", f"{workers!r} with engine {engine!r}",
                              "an integer >= 1 with --engine local")
    if isinstance(chunk, bool) or not isinstance(chunk, int) or not 1 <= chunk <= 10 ** 6:
        raise ValidationError("--chunk", f"{chunk!r}", "an integer in [1, 10^6] (paths per task)")


def _run_prepared(b: Build, spec: CampaignSpec, out: Path, prog, s: Setup, engine: str,
                  scheduler: str | None, workers: int | None, chunk: int,
                  progress: bool) -> CampaignResult:
    """:func:`run_campaign` once every argument is checked and the program compiled."""
    done, tables = _prepare(out, _spec_record(spec, b, prog))
    todo = _chunks(spec, chunk, done)
    total = spec.paths * len(spec.points())
    bar = _bar(total, total - sum(c for _, _, c in todo), progress)
    chunks = out / "chunks"

    def keep(result: dict) -> None:
        table = _table(b, spec, result)
        first = result["first"]
        name = f"point{result['point']:04d}_paths{first:09d}-{first + table.num_rows:09d}.parquet"
        _write_table(chunks / name, table)
        tables.append(table)
        if bar is not None:
            bar.update(table.num_rows)

    seconds = 0.0
    try:
        if todo:
            if engine == "serial":
                start = time.perf_counter()
                for point, first, count in todo:
                    keep(run_chunk(prog, s, point, first, count))
                seconds = time.perf_counter() - start
            else:
                seconds = _run_dask(prog, s, todo, keep, engine, scheduler, workers)
    finally:
        if bar is not None:
            bar.close()
    table = _assemble(tables, spec)
    _write_table(out / "paths.parquet", table)
    write_report(out, b, spec, table, prog)
    for path in chunks.iterdir():
        path.unlink()
    chunks.rmdir()
    return CampaignResult(out, table, sum(c for _, _, c in todo), seconds, s.steps)


def _run_dask(prog, s: Setup, todo: list, keep, engine: str, scheduler: str | None,
              workers: int | None) -> float:
    """Run the chunks ``todo`` on a cluster; the seconds from the first task to the last result
    (the cluster's start-up and the program's broadcast excluded)."""
    from distributed import Client, LocalCluster, as_completed

    cluster = None
    if engine == "local":
        cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                               processes=True, dashboard_address=":0")
        client = Client(cluster)
    else:
        client = Client(scheduler, timeout="30s")
    try:
        shared = client.scatter([prog, s], broadcast=True)
        start = time.perf_counter()
        futures = [client.submit(run_chunk, shared[0], shared[1], point, first, count,
                                 pure=False) for point, first, count in todo]
        for future in as_completed(futures):
            keep(future.result())
            future.release()
        return time.perf_counter() - start
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _assemble(tables: list, spec: CampaignSpec):
    import pyarrow as pa

    table = pa.concat_tables(tables).sort_by([("point", "ascending"), ("path", "ascending")]) \
        .combine_chunks()
    expected = spec.paths * len(spec.points())
    if table.num_rows != expected:
        raise RuntimeError(f"campaign has {table.num_rows} rows, expected {expected}")
    return table


def _bar(total: int, initial: int, progress: bool):
    if not progress:
        return None
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, desc="campaign", unit="path", mininterval=0.5)


def summary(table, spec: CampaignSpec) -> list[dict]:
    """Per grid point: paths, falls and the Clopper–Pearson 95 % bound, RMS quantiles over the
    paths that stood, peak effort and travel."""
    frame = {name: table.column(name).to_numpy(zero_copy_only=False)
             for name in table.column_names}
    rows = []
    for point, mismatch, scale in spec.points():
        sel = frame["point"] == point
        fell = frame["fell"][sel]
        stood = ~fell
        rms = frame["rms"][sel][stood]
        effort = frame["peak_effort"][sel][stood]
        row = {"point": point, "mismatch": mismatch, "noise_scale": scale, "paths": int(sel.sum()),
               "falls": int(fell.sum()),
               "fall_bound": clopper_pearson_upper(int(fell.sum()), int(sel.sum())),
               "first_fall": float(np.min(frame["fell_at"][sel][fell])) if fell.any()
               else float("nan"),
               "left_limits": int(frame["left_limits"][sel].sum())}
        for q in (50, 95, 99):
            row[f"rms_p{q}"] = float(np.percentile(rms, q)) if rms.size else float("nan")
        row["peak_effort_p99"] = float(np.percentile(effort, 99)) if effort.size else float("nan")
        row["peak_effort_max"] = float(np.max(effort)) if effort.size else float("nan")
        travel = [c for c in table.column_names if c.startswith("travel_")]
        row["travel"] = {c: float((np.min if "_min" in c else np.max)(frame[c][sel]))
                         for c in travel}
        rows.append(row)
    return rows


def write_report(out: Path, b: Build, spec: CampaignSpec, table, prog) -> None:
    """``report.md`` and ``campaign.png`` of a finished campaign."""
    from .report import labels

    rows = summary(table, spec)
    lab = labels(b.design.robot)
    units, effort = lab.unit, lab.effort
    lines = [f"# Campaign: {b.design.name}", "",
             f"- controller: `{b.design.name}_controller_step` of the design's generated C "
             f"on `{b.design.name}_plant_step_p`, compiled (`gcc {' '.join(prog_flags())}`), "
             f"runner {prog.key}",
             "- rig: " + ("none (an ideal actuator, no friction, no delay)" if spec.rig is None
                          else spec.rig.describe(b.design.robot)),
             f"- grid: {len(spec.mismatch)} plant(s) × {len(spec.noise_scale)} noise multiple(s) "
             f"of the design's gains {list(b.design.controller.noise)}, {spec.paths} paths each "
             f"({spec.paths * len(rows)} in all), seed {spec.seed}",
             f"- each path: {spec.t_end:g} s from t0 = {b.design.reference.weights.t0:g} s at "
             f"dt = {b.design.controller.dt:g} s, the actuated joints at rest on the plan, "
             f"q_b(0) = {spec.start:g} {units}; fell when |q_b| ≥ {spec.fall_angle:g} {units}; "
             f"RMS of q_b - q_bd over [{spec.window[0]:g}, {spec.window[1]:g}] s, over the paths "
             "that stood",
             "- fall probability: falls / paths, with its one-sided Clopper–Pearson 95 % upper "
             "bound", "",
             f"| point | plant | noise × | paths | fell | P(fall) ≤ (95 %) | {lab.passive} RMS "
             f"p50 ({units}) | "
             f"p95 | p99 | peak effort p99 ({effort}) | max | travel (all paths) | off limits |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        travel = ", ".join(f"{k.replace('travel_', '')} {v:+.3g}" for k, v in r["travel"].items())
        lines.append(f"| {r['point']} | {r['mismatch']} | {r['noise_scale']:g} | {r['paths']} | "
                     f"{r['falls']} | {r['fall_bound']:.3g} | {r['rms_p50']:.3g} | "
                     f"{r['rms_p95']:.3g} | {r['rms_p99']:.3g} | {r['peak_effort_p99']:.3g} | "
                     f"{r['peak_effort_max']:.3g} | {travel} | {r['left_limits']} |")
    lines += ["", "![fall bound and RMS over the grid](campaign.png)", "",
              "`paths.parquet` holds one row per path (columns: "
              + ", ".join(f"`{c}`" for c in table.column_names) + ")."]
    _write_atomically(out / "report.md", ("\n".join(lines) + "\n").encode())
    _write_atomically(out / "campaign.png", _figure(rows, spec, f"{lab.passive} RMS p95 "
                                                    f"({units})"))


def prog_flags() -> tuple:
    from .runner import CFLAGS

    return CFLAGS


def _figure(rows: list[dict], spec: CampaignSpec, rms_label: str) -> bytes:
    """Heat maps over the grid (plants × noise multiples), or curves where one axis has a
    single value: the fall probability's 95 % bound and the RMS p95."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shape = (len(spec.mismatch), len(spec.noise_scale))
    bound = np.array([r["fall_bound"] for r in rows]).reshape(shape)
    rms = np.array([r["rms_p95"] for r in rows]).reshape(shape)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), layout="constrained")
    panels = ((bound, "P(fall), 95 % upper bound", ""), (rms, rms_label, ""))
    labels = [m if len(m) < 28 else m[:25] + "…" for m in spec.mismatch]
    for ax, (values, title, _) in zip(axes, panels):
        if min(shape) > 1:
            image = ax.imshow(values, aspect="auto", cmap="viridis", origin="lower")
            fig.colorbar(image, ax=ax)
            ax.set_xticks(range(shape[1]), [f"{s:g}" for s in spec.noise_scale])
            ax.set_yticks(range(shape[0]), labels, fontsize=7)
            ax.set_xlabel("noise multiple of the design's gains")
            for (i, j), v in np.ndenumerate(values):
                ax.text(j, i, f"{v:.2g}", ha="center", va="center", fontsize=7, color="w")
        elif shape[1] > 1:
            ax.plot(spec.noise_scale, values[0], "o-")
            ax.set_xlabel("noise multiple of the design's gains")
        else:
            ax.plot(range(shape[0]), values[:, 0], "o-")
            ax.set_xticks(range(shape[0]), labels, rotation=20, fontsize=7, ha="right")
            ax.set_xlabel("plant")
        ax.set_title(title)
    fig.suptitle(f"{spec.paths} paths per point, seed {spec.seed}")
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110, metadata={"Software": None})
    plt.close(fig)
    return buffer.getvalue()


def parse_noise_scales(text: str) -> tuple[float, ...]:
    """``"1,2,5"`` → ``(1.0, 2.0, 5.0)``."""
    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        values = ()
    if not values or not all(math.isfinite(v) and v >= 0 for v in values):
        raise ValidationError("--noise-scale", f"{text!r}",
                              "comma-separated multiples >= 0, e.g. 1,2,5,10")
    return values
