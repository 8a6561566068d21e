"""The compiled batch runner: blocks of closed-loop paths at the speed of the generated C.

A :class:`Program` is the C of one closed loop — a controller step ``(xc, x, t) -> (xc_next,
tau_a)``, the parametric plant ``(x, tau_a, dW, p) -> x_next`` and optionally a monitor ``(xc, x,
t) -> signals`` — with the loop of ``templates/runner.c`` around it. It is plain data (source
text and sizes), so it can be sent to a Dask worker, which compiles it once (``gcc -O2``, cached
on disk by the hash of the sources and flags) and loads it with ctypes. :func:`run_block` runs a
block of paths in one call, with no Python per step, and returns per-path metrics, or whole
trajectories where the caller asks for them (:func:`pjnn_sym.simulate.simulate`).

Increments. Unless given, the increments of path ``i`` at step ``k`` are ``√dt z`` with ``z``
from Box–Muller on the Philox4x64-10 block at counter ``(k, i, block, 0)`` and key ``(seed,
STREAM)`` (:func:`philox`, :func:`normals`): they depend on ``(seed, i, k)`` only, so a path is
the same in any block, on any worker, in any chunking.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from .errors import ValidationError
from .render import render
from .stages import Build

STREAM = 0x706A6E6E5F73796D  # "pjnn_sym": the second Philox key word
# -ffp-contract=off: no fused multiply-add, so every operation rounds as written on every CPU;
# -fno-math-errno, -fno-semantic-interposition and -fno-plt change no value (errno is never read;
# the generated functions are called directly rather than through the PLT)
CFLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-ffp-contract=off", "-fno-math-errno",
          "-fno-semantic-interposition", "-fno-plt")
METRICS = ("fell", "fell_at", "rms", "peak_effort", "peak_qb", "steps")
_PHILOX_M = (np.uint64(0xD2E7470EE14C6C93), np.uint64(0xCA5A826395121157))
_PHILOX_W = (np.uint64(0x9E3779B97F4A7C15), np.uint64(0xBB67AE8584CAA73B))
_LOADED: dict[str, ctypes.CDLL] = {}


MAX_DELAY = 32  # periods of measurement delay the runner holds (templates/runner.c)


def check_delay(name: str, delay: object) -> int:
    """A measurement delay: an integer number of periods in ``[0, MAX_DELAY]``."""
    if isinstance(delay, bool) or not isinstance(delay, (int, np.integer)) \
            or not 0 <= delay <= MAX_DELAY:
        raise ValidationError(name, f"{delay!r}", f"an integer number of periods in [0, "
                              f"{MAX_DELAY}]")
    return int(delay)


@dataclass(frozen=True)
class Measurement:
    """What the runner's controller sees: encoder positions ``res · round(q / res)`` (``res`` per
    joint, 0: exact), ``delay`` periods of measurement delay (the default of :func:`run_block`'s
    ``delay``), then the estimator (if any) from the positions; without an estimator the
    velocities pass as measured."""

    resolution: tuple = ()
    delay: int = 0
    estimator: bool = False

    def render(self, n: int, estimator_name: str, ne: int) -> dict:
        res = self.resolution or (0.0,) * n
        if len(res) != n or any(not r >= 0 for r in res):
            raise ValidationError("measurement.resolution", f"{res!r}", f"{n} values >= 0")
        check_delay("measurement.delay", self.delay)
        active = self != Measurement()
        return dict(SENSE=int(active), NE=ne if self.estimator else 0,
                    RESOLUTION=", ".join(repr(float(r)) for r in res),
                    ESTIMATOR=estimator_name)


@dataclass(frozen=True)
class Program:
    """The C sources of one closed loop and its sizes (``nx`` plant state, ``nxc`` controller
    state, ``na`` efforts, ``nw`` increments, ``np`` plant parameters, ``nm`` monitor signals)."""

    sources: tuple  # ((file name, text), ...): the runner first
    nx: int
    nxc: int
    na: int
    nw: int
    np: int
    nm: int
    label: str = ""
    delay: int = 0  # run_block's default measurement delay
    sensed: bool = False  # built with a Measurement: run_block may delay
    portable: bool = False  # compiled with CFLAGS alone, without this machine's host_flags()

    @property
    def key(self) -> str:
        """The program: its sources and the portable :data:`CFLAGS`, the same on every machine
        (what campaigns record and compare on resuming)."""
        digest = hashlib.sha256(repr(CFLAGS).encode())
        for name, text in self.sources:
            digest.update(name.encode() + b"\0" + text.encode() + b"\0")
        return digest.hexdigest()[:24]

    @property
    def library_key(self) -> str:
        """The compiled library's file name in the cache: the program, the flags this machine
        compiles it with, its architecture and gcc's version (a cache shared between machines
        never loads another machine's library)."""
        digest = hashlib.sha256((self.key + repr(compile_flags(self.portable))
                                 + repr(_toolchain())).encode())
        return digest.hexdigest()[:24]


@functools.lru_cache(maxsize=1)
def _toolchain() -> tuple:
    """This machine's architecture and gcc's version."""
    import platform

    try:
        version = subprocess.run(["gcc", "-dumpfullversion", "-dumpversion"], capture_output=True,
                                 text=True, timeout=60).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        version = ""
    return platform.machine(), version


@functools.lru_cache(maxsize=1)
def host_flags() -> tuple:
    """Flags this machine's CPU allows that change the speed of the runner but no result:
    ``-mavx`` on an x86-64 CPU with AVX (Linux, from ``/proc/cpuinfo``), else none.

    With AVX the scalar arithmetic is VEX-encoded, as glibc's own AVX/FMA paths of ``sin``,
    ``exp`` and ``log`` are, which avoids SSE/AVX transitions around libm calls. Measured on the
    certificate's loop (encoders, estimator, rig) on one core, in interleaved runs: 1.15× the
    portable build's speed; on the loop without the rig about 1.02× (benchmarks/CAMPAIGN.md).
    The operations and their rounding are the same (no contraction, ``-ffp-contract=off``), so
    the metrics are bit for bit those of the portable build (tests/test_runner.py); a certificate
    records :data:`CFLAGS`, which every machine shares.
    """
    import platform

    if platform.machine().lower() not in ("x86_64", "amd64"):
        return ()
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as info:
            for line in info:
                if line.startswith("flags"):
                    return ("-mavx",) if "avx" in line.split(":", 1)[1].split() else ()
    except OSError:
        pass
    return ()


def compile_flags(portable: bool = False) -> tuple:
    """The runner's gcc flags on this machine: :data:`CFLAGS`, then :func:`host_flags` unless
    ``portable``."""
    return CFLAGS if portable else CFLAGS + host_flags()


def _work_sizes(functions) -> dict:
    return dict(SZ_ARG=max(max(f.sz_arg() for f in functions), 4),
                SZ_RES=max(max(f.sz_res() for f in functions), 2),
                SZ_IW=max(max(f.sz_iw() for f in functions), 1),
                SZ_W=max(max(f.sz_w() for f in functions), 1))


def _check_signatures(step: ca.Function, plant: ca.Function, monitor: ca.Function | None) -> None:
    nx = plant.size1_in(0)
    if step.n_in() != 3 or step.n_out() != 2 or step.size1_in(1) != nx \
            or step.size1_out(1) != plant.size1_in(1):
        raise ValidationError("controller step", f"{step.name()} has inputs "
                              f"{[step.size_in(i) for i in range(step.n_in())]}",
                              f"(xc, x ({nx}), t) -> (xc_next, tau_a ({plant.size1_in(1)}))")
    if plant.n_in() != 4 or plant.n_out() != 1:
        raise ValidationError("plant step", f"{plant.name()}", "(x, tau_a, dW, p) -> x_next "
                              "(sde.parametric_plant_step)")
    if monitor is not None and (monitor.n_in() != 3 or monitor.size1_in(0) != step.size1_in(0)):
        raise ValidationError("monitor", f"{monitor.name()}", "(xc, x, t) -> signals, on the "
                              "step's controller state")


def program(step: ca.Function, plant: ca.Function, monitor: ca.Function | None = None,
            label: str = "", measurement: Measurement = Measurement(),
            estimator: ca.Function | None = None) -> Program:
    """The runner of ``step`` and ``plant`` (and ``monitor``, and ``estimator`` ``(e, q) -> (e_next,
    x_hat)`` behind ``measurement``), their C emitted by CasADi."""
    from .codegen import emit_c

    _check_signatures(step, plant, monitor)
    if measurement.estimator != (estimator is not None):
        raise ValidationError("estimator", f"{estimator!r} with {measurement!r}",
                              "an estimator exactly when measurement.estimator is True")
    names = {"CTRL": "pjnn_run_ctrl", "PLANT": "pjnn_run_plant", "MONITOR": "pjnn_run_monitor",
             "ESTIMATOR": "pjnn_run_estimator"}
    functions = [_renamed(step, names["CTRL"]), _renamed(plant, names["PLANT"])]
    if monitor is not None:
        functions.append(_renamed(monitor, names["MONITOR"]))
    if estimator is not None:
        functions.append(_renamed(estimator, names["ESTIMATOR"]))
    source, header = emit_c("pjnn_run_fns", tuple(functions), "", single=False)
    runner = render("runner.c", HEADER="pjnn_run_fns.h", MONITOR=names["MONITOR"],
                    CTRL=names["CTRL"], PLANT=names["PLANT"], STREAM=hex(STREAM),
                    MAX_DELAY=MAX_DELAY,
                    **measurement.render(plant.size1_in(0) // 2, names["ESTIMATOR"],
                                         estimator.size1_in(0) if estimator is not None else 0),
                    **_sizes(step, plant, monitor), **_work_sizes(functions))
    return Program((("runner.c", runner), ("pjnn_run_fns.c", source),
                    ("pjnn_run_fns.h", header)), plant.size1_in(0), step.size1_in(0),
                   plant.size1_in(1), plant.size1_in(2), plant.size1_in(3),
                   monitor.size1_out(0) if monitor is not None else 0, label,
                   measurement.delay, measurement != Measurement())


def artefact_program(folder, b: Build, measurement: Measurement = Measurement()) -> Program:
    """The runner around a generated folder's own C (``<name>.c``: the artefact itself, its
    ``controller_step``, ``plant_step_p`` and, behind a ``measurement`` with the estimator,
    ``estimator_step``: what ``ctrl_step_q`` runs), for the build ``b`` it was generated from."""
    name = b.design.name
    step, plant = b.controller.step, b.plant_step_p
    used = [step, plant]
    ne = 0
    if measurement.estimator:
        if b.estimator is None:
            raise ValidationError("measurement.estimator", "is True for a design without sensing",
                                  "a design with sensing= (its estimator_step)")
        used.append(b.estimator.step)
        ne = b.estimator.step.size1_in(0)
    files = folder.files
    runner = render("runner.c", HEADER=f"{name}.h", MONITOR=f"{name}_controller_step",
                    CTRL=f"{name}_controller_step", PLANT=f"{name}_plant_step_p",
                    STREAM=hex(STREAM), MAX_DELAY=MAX_DELAY,
                    **measurement.render(plant.size1_in(0) // 2, f"{name}_estimator_step", ne),
                    **_sizes(step, plant, None), **_work_sizes(used))
    return Program((("runner.c", runner), (f"{name}.c", files[f"{name}.c"].decode()),
                    (f"{name}.h", files[f"{name}.h"].decode())), plant.size1_in(0),
                   step.size1_in(0), plant.size1_in(1), plant.size1_in(2), plant.size1_in(3), 0,
                   f"{name} (generated C)", measurement.delay, measurement != Measurement())


def _sizes(step, plant, monitor) -> dict:
    return dict(NX=plant.size1_in(0), NXC=step.size1_in(0), NA=plant.size1_in(1),
                NW=plant.size1_in(2), NP=plant.size1_in(3),
                NM=monitor.size1_out(0) if monitor is not None else 0)


def _renamed(fn: ca.Function, name: str) -> ca.Function:
    args = [ca.MX.sym(fn.name_in(i), fn.sparsity_in(i)) for i in range(fn.n_in())]
    outs = fn.call(args)
    return ca.Function(name, args, [ca.densify(o) for o in outs],
                       [fn.name_in(i) for i in range(fn.n_in())],
                       [fn.name_out(i) for i in range(fn.n_out())])


def cache_dir() -> Path:
    """Where compiled runners are kept: ``$PJNN_SYM_CACHE``, else ``$XDG_CACHE_HOME/pjnn_sym``,
    else ``~/.cache/pjnn_sym`` (a temporary folder if that is not writable)."""
    root = os.environ.get("PJNN_SYM_CACHE")
    if root:
        return Path(root)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    path = Path(base) / "pjnn_sym"
    try:
        path.mkdir(parents=True, exist_ok=True)
        return path
    except OSError:
        return Path(tempfile.gettempdir()) / "pjnn_sym_cache"


def load(prog: Program) -> ctypes.CDLL:
    """The compiled library of ``prog`` (built once per machine, loaded once per process)."""
    key = prog.library_key
    if key in _LOADED:
        return _LOADED[key]
    folder = cache_dir() / "runner"
    folder.mkdir(parents=True, exist_ok=True)
    library = folder / f"{key}.so"
    if not library.exists():
        with tempfile.TemporaryDirectory(dir=folder) as scratch:
            for name, text in prog.sources:
                Path(scratch, name).write_text(text)
            staged = Path(scratch, "runner.so")
            sources = [str(Path(scratch, name)) for name, _ in prog.sources
                       if name.endswith(".c")]
            result = subprocess.run(["gcc", *compile_flags(prog.portable), f"-I{scratch}", "-o", str(staged),
                                     *sources, "-lm"], capture_output=True, text=True)
            if result.returncode != 0:
                raise RuntimeError(f"gcc failed on the runner of {prog.label or key}:\n"
                                   + result.stderr[-3000:])
            os.replace(staged, library)  # atomic: concurrent workers never see half a library
    lib = ctypes.CDLL(str(library))
    double_p, i64 = ctypes.POINTER(ctypes.c_double), ctypes.c_int64
    lib.pjnn_run.restype = ctypes.c_int
    lib.pjnn_run.argtypes = [i64, i64, i64, ctypes.c_uint64, double_p, double_p, double_p,
                             double_p, double_p, double_p, i64, ctypes.c_double,
                             ctypes.c_double, ctypes.c_double, double_p, i64,
                             i64, ctypes.c_double, ctypes.c_int, double_p, double_p, double_p,
                             double_p, i64, double_p]
    u64_p = ctypes.POINTER(ctypes.c_uint64)
    lib.pjnn_philox.argtypes = [u64_p, u64_p, u64_p]
    lib.pjnn_normals.argtypes = [ctypes.c_uint64, ctypes.c_uint64, ctypes.c_uint64, ctypes.c_int,
                                 double_p]
    lib.pjnn_sizes.argtypes = [ctypes.POINTER(ctypes.c_int64)]
    sizes = np.zeros(7, dtype=np.int64)
    lib.pjnn_sizes(sizes.ctypes.data_as(ctypes.POINTER(ctypes.c_int64)))
    if tuple(sizes[:6]) != (prog.nx, prog.nxc, prog.na, prog.nw, prog.np, prog.nm):
        raise RuntimeError(f"runner {library} has sizes {sizes[:6]}, expected "
                           f"{(prog.nx, prog.nxc, prog.na, prog.nw, prog.np, prog.nm)}")
    _LOADED[key] = lib
    return lib


def _pointer(array: np.ndarray | None):
    if array is None:
        return None
    return array.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


@dataclass(frozen=True)
class Block:
    """What :func:`run_block` returns: per-path metrics and, if asked, the trajectories."""

    metrics: np.ndarray  # (paths, 6 + 2 n + n_a): METRICS, min and max of every joint, peak |τ_j|
    x: np.ndarray | None = None  # (paths, steps + 1, nx)
    tau: np.ndarray | None = None  # (paths, steps, na)
    signals: np.ndarray | None = None  # (paths, steps, nm)
    snapshots: np.ndarray | None = None  # (paths, 1 + steps // snapshot_every, nxc)

    def column(self, name: str) -> np.ndarray:
        return self.metrics[:, METRICS.index(name)]

    def travel(self) -> tuple[np.ndarray, np.ndarray]:
        """Each joint's smallest and largest position, ``(paths, n)`` each."""
        n = (self.metrics.shape[1] - len(METRICS) + 1) // 3
        return self.metrics[:, 6:6 + n], self.metrics[:, 6 + n:6 + 2 * n]

    def peak_effort(self) -> np.ndarray:
        """Each actuated joint's largest ``|τ|``, ``(paths, n - 1)``."""
        n = (self.metrics.shape[1] - len(METRICS) + 1) // 3
        return self.metrics[:, 6 + 2 * n:]


def run_block(prog: Program, x0: np.ndarray, xc0: np.ndarray, p: np.ndarray, *, seed: int,
              first_path: int, steps: int, t0: float, dt: float, q_bd: np.ndarray,
              window: tuple[int, int], fall_angle: float, scale=None,
              increments: np.ndarray | None = None, stop_on_fall: bool = True,
              record: bool = False, snapshot_every: int | None = None,
              lag=None, delay: int | None = None, jitter: float = 0.0) -> Block:
    """Run ``len(x0)`` paths (numbers ``first_path …``) of ``prog`` in one C call.

    Parameters
    ----------
    x0 : (paths, nx)
        Initial plant states.
    xc0 : (nxc,)
        Initial controller state (every path).
    p : (np,)
        Plant parameters (:func:`pjnn_sym.dynamics.plant_parameters`).
    seed : int
        The campaign seed (the Philox key); path ``first_path + i`` draws its own increments.
    q_bd : (steps + 1,)
        The passive joint's target at the sample times ``t0 + k dt``.
    window : (first, last)
        Sample indices (inclusive) of the RMS window.
    scale : (nw,), optional
        Multiplies each increment (a noise multiple; default 1).
    increments : (paths, steps, nw), optional
        Use these increments (then scaled) instead of the counter-based ones.
    record : bool
        Also return the trajectories (``x``, ``tau``, and ``signals`` with a monitor).
    lag : (na,), optional
        Actuator time constants (s; 0 or None: the effort acts at once): the plant sees
        ``τ_act`` with ``τ_act += α (τ - τ_act)``, ``α = 1 - exp(-dt/T)``, from ``τ_act = 0``.
    delay : int, optional
        Measurement delay in periods (default the program's ``Measurement.delay``; 0 without a
        measurement).
    jitter : float
        Sample-time jitter in ``[0, 0.5)``: each period the plant advances by
        ``dt (1 + jitter (2u - 1))``, ``u`` uniform from the path's own counter stream, by its
        last parameter (the parametric plant's step scale, :func:`pjnn_sym.sde.rig_names`).
    """
    lib = load(prog)
    x0 = np.ascontiguousarray(x0, dtype=float)
    paths = x0.shape[0]
    if x0.shape != (paths, prog.nx):
        raise ValidationError("x0", f"has shape {x0.shape}", f"(paths, {prog.nx})")
    xc0 = np.ascontiguousarray(xc0, dtype=float).ravel()
    p = np.ascontiguousarray(p, dtype=float).ravel()
    if xc0.size != prog.nxc or p.size != prog.np:
        raise ValidationError("xc0 / p", f"have {xc0.size} / {p.size} entries",
                              f"{prog.nxc} / {prog.np}")
    q_bd = np.ascontiguousarray(q_bd, dtype=float)
    if q_bd.shape != (steps + 1,):
        raise ValidationError("q_bd", f"has shape {q_bd.shape}", f"({steps + 1},)")
    scale = np.ascontiguousarray(np.ones(prog.nw) if scale is None else scale, dtype=float)
    if scale.shape != (prog.nw,) or not np.all(np.isfinite(scale)):
        raise ValidationError("scale", f"has shape {scale.shape}", f"({prog.nw},) finite "
                              "multiples of the increments")
    if increments is not None:
        increments = np.ascontiguousarray(increments, dtype=float)
        if increments.shape != (paths, steps, prog.nw):
            raise ValidationError("increments", f"has shape {increments.shape}",
                                  f"({paths}, {steps}, {prog.nw})")
    lags = np.zeros(prog.na) if lag is None else np.asarray(lag, dtype=float).ravel()
    if lags.shape != (prog.na,) or not np.all(np.isfinite(lags)) or np.any(lags < 0):
        raise ValidationError("lag", f"{lags.tolist()}", f"{prog.na} time constants >= 0 s")
    alpha = np.ascontiguousarray([1.0 if T == 0.0 else -np.expm1(-dt / T) for T in lags])
    delay = prog.delay if delay is None else check_delay("delay", delay)
    if delay and not prog.sensed:
        raise ValidationError("delay", f"{delay} periods for a runner without a measurement",
                              "0, or a program built with a Measurement")
    if not (isinstance(jitter, (int, float)) and 0.0 <= jitter < 0.5):
        raise ValidationError("jitter", f"{jitter!r}", "a fraction of dt in [0, 0.5)")
    n = prog.nx // 2
    metrics = np.empty((paths, len(METRICS) + 2 * n + prog.na))
    # recorded rows past a fall where the path stopped stay NaN
    x_rec = np.full((paths, steps + 1, prog.nx), np.nan) if record else None
    tau_rec = np.full((paths, steps, prog.na), np.nan) if record else None
    sig_rec = np.full((paths, steps, prog.nm), np.nan) if record and prog.nm else None
    every = int(snapshot_every) if snapshot_every else 0
    snap_rec = np.full((paths, 1 + steps // every, prog.nxc), np.nan) if every else None
    status = lib.pjnn_run(paths, int(first_path), int(steps), ctypes.c_uint64(int(seed)),
                          _pointer(x0), _pointer(xc0), _pointer(p), _pointer(scale),
                          _pointer(increments), _pointer(alpha), int(delay), float(jitter),
                          float(t0), float(dt), _pointer(q_bd),
                          int(window[0]), int(window[1]), float(fall_angle), int(stop_on_fall),
                          _pointer(metrics), _pointer(x_rec), _pointer(tau_rec),
                          _pointer(sig_rec), max(every, 1), _pointer(snap_rec))
    if status < 0:
        raise RuntimeError(f"{prog.label or 'runner'}: the runner refused delay {delay} / "
                           f"jitter {jitter}")
    if status:
        raise RuntimeError(f"{prog.label or 'runner'}: a generated function returned an error "
                           f"on path {first_path + status - 1}")
    return Block(metrics, x_rec, tau_rec, sig_rec, snap_rec)


def philox(counter, key) -> np.ndarray:
    """Philox4x64-10 of ``counter`` ``(..., 4)`` under ``key`` ``(..., 2)`` (uint64), in numpy:
    the generator of the runner, vectorised (a test checks it against numpy.random.Philox)."""
    c = [np.array(counter, dtype=np.uint64)[..., j] for j in range(4)]
    k = [np.array(key, dtype=np.uint64)[..., j] for j in range(2)]
    with np.errstate(over="ignore"):
        for _ in range(10):
            hi0, lo0 = _mulhilo(_PHILOX_M[0], c[0])
            hi1, lo1 = _mulhilo(_PHILOX_M[1], c[2])
            c = [hi1 ^ c[1] ^ k[0], lo1, hi0 ^ c[3] ^ k[1], lo0]
            k = [k[0] + _PHILOX_W[0], k[1] + _PHILOX_W[1]]
    return np.stack(c, axis=-1)


def _mulhilo(a: np.uint64, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    mask, shift = np.uint64(0xFFFFFFFF), np.uint64(32)
    a_lo, a_hi, b_lo, b_hi = a & mask, a >> shift, b & mask, b >> shift
    lo_lo, hi_lo, lo_hi, hi_hi = a_lo * b_lo, a_hi * b_lo, a_lo * b_hi, a_hi * b_hi
    cross = (lo_lo >> shift) + (hi_lo & mask) + lo_hi
    return (hi_lo >> shift) + (cross >> shift) + hi_hi, a * b


def normals(seed: int, paths, steps: int, count: int) -> np.ndarray:
    """The runner's standard normals, ``(len(paths), steps, count)``, in numpy (the increments
    are ``√dt`` times these)."""
    paths = np.asarray(paths, dtype=np.uint64)
    blocks = (count + 3) // 4
    k, i, b = np.meshgrid(np.arange(steps, dtype=np.uint64), paths,
                          np.arange(blocks, dtype=np.uint64), indexing="ij")
    counter = np.stack([k, i, b, np.zeros_like(k)], axis=-1)
    key = np.broadcast_to(np.array([seed, STREAM], dtype=np.uint64), counter.shape[:-1] + (2,))
    r = philox(counter, key) >> np.uint64(11)  # (steps, paths, blocks, 4)
    unit = 1.0 / 9007199254740992.0
    u0 = (r[..., 0::2] + np.uint64(1)).astype(float) * unit
    u1 = r[..., 1::2].astype(float) * unit
    radius = np.sqrt(-2.0 * np.log(u0))
    angle = 6.283185307179586 * u1
    z = np.stack([radius * np.cos(angle), radius * np.sin(angle)], axis=-1)  # pairs
    z = z.reshape(steps, paths.size, 4 * blocks)[..., :count]
    return z.transpose(1, 0, 2)
