"""PNG plots of the offline design: the LQR tables and the passive-joint plan (matplotlib)."""

from __future__ import annotations

import io
import os
import textwrap
from pathlib import Path

import numpy as np

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from .deploy import demo_columns  # noqa: E402
from .errors import ValidationError  # noqa: E402
from .fileio import write_file_atomically  # noqa: E402
from .stages import Build  # noqa: E402


def _save(figure, path: Path, files: dict | None = None) -> None:
    """Render a PNG in memory; store it in ``files`` under ``plots/<name>`` (to be written with
    the rest of a generated folder, atomically) or, without ``files``, write it to ``path`` by a
    rename."""
    buffer = io.BytesIO()
    try:
        figure.savefig(buffer, format="png", dpi=110, metadata={"Software": None})
    finally:
        plt.close(figure)
    if files is None:
        write_file_atomically(path, buffer.getvalue())
    else:
        files[f"plots/{Path(path).name}"] = buffer.getvalue()


def _finish(figure, axes, titles, suptitle: str) -> None:
    """Titles, grids and legends of a stacked figure sharing its time axis."""
    for axis, title in zip(axes, titles):
        axis.set_title("\n".join(textwrap.wrap(title, 80)))
        axis.grid(True, alpha=0.3)
        axis.legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("t (s)")
    figure.suptitle("\n".join(textwrap.wrap(suptitle, 90)))
    figure.set_layout_engine("constrained")  # tight_layout warns on long titles and legends


def design_plots(b: Build, folder: str | os.PathLike, files: dict | None = None) -> list[Path]:
    """``lqr_gains.png`` (K_d, C_d, F_η against t) and ``plan.png`` into ``folder`` (or into
    ``files`` as ``plots/<name>``, see :func:`_save`)."""
    if b.reference is None:
        return []
    folder = Path(folder)
    names = b.design.robot.joint_names
    lqr, plan = b.lqr, b.plan
    n_a = lqr.weights.n_a
    figure, axes = plt.subplots(3, 1, sharex=True, figsize=(7, 7))
    for i in range(n_a):
        for j in range(n_a):
            axes[0].plot(lqr.t, lqr.K_d[:, i, j], label=f"K_d[{i},{j}]")
            axes[1].plot(lqr.t, lqr.C_d[:, i, j], label=f"C_d[{i},{j}]")
        axes[2].plot(lqr.t, lqr.F_eta[:, i], label=f"F_η[{i}]")
    # the reference model M_d q̈_m = -K_d q_m - C_d q̇_m + r_m (13) sets the gains' units
    for axis, unit in zip(axes, ("M_d / s²", "M_d / s", "M_d · (m/s² or rad/s²)")):
        axis.set_ylabel(unit)
    _finish(figure, axes, ("K_d(t)  (22)", "C_d(t)  (22)", "F_η(t)  (22)"),
            f"{b.design.name}: finite-horizon LQR of the reference model")
    lqr_path = folder / "lqr_gains.png"
    _save(figure, lqr_path, files)

    figure, axes = plt.subplots(3, 1, sharex=True, figsize=(7, 7))
    axes[0].plot(plan.t, plan.q_bd, "k--", label=f"q_bd (target of {names[-1]})")
    axes[0].plot(plan.t, plan.q_b, label=f"{names[-1]} on the plan")
    for i in range(n_a):
        axes[1].plot(plan.t, plan.q_ad[:, i], label=f"q_ad {names[i]}")
        axes[2].plot(plan.t, plan.v[:, i], label=f"v* = q̈_ad {names[i]}")
    links = b.design.robot.links
    unit = ["rad" if link.is_revolute else "m" for link in links]
    axes[0].set_ylabel(f"{names[-1]} ({unit[-1]})")
    axes[1].set_ylabel(", ".join(f"{names[i]} ({unit[i]})" for i in range(n_a)))
    axes[2].set_ylabel(", ".join(f"{names[i]} ({unit[i]}/s²)" for i in range(n_a)))
    _finish(figure, axes, ("passive joint (45)", "planned actuated positions",
                           "planned accelerations v* (46)"),
            f"{b.design.name}: nominal noise-free plan")
    plan_path = folder / "plan.png"
    _save(figure, plan_path, files)
    return [lqr_path, plan_path]


COLOURS = {"honn": "C0", "honn_zero": "C3", "model": "C2", "lqr": "C1", "nominal": "C5"}


def _band(axis, t, values, key, label):
    """Median and 5–95 % band over the paths (rows) of ``values``."""
    with np.errstate(invalid="ignore"):
        lo, mid, hi = np.nanpercentile(values, [5, 50, 95], axis=0)
    axis.fill_between(t, lo, hi, color=COLOURS.get(key, "C4"), alpha=0.25, linewidth=0)
    axis.plot(t, mid, color=COLOURS.get(key, "C4"), linewidth=1.0,
              label=f"{label} (median, 5-95 % of {len(values)} paths)")


def study_plots(study, b: Build, folder: str | os.PathLike, prefix: str = "study",
                title: str = "tracking study", files: dict | None = None) -> list[Path]:
    """The tracking study's figures (``<prefix>_*.png``) into ``folder``; returns their paths.

    ``study_pole.png``: the passive joint against its target (HONN paths, median and 5–95 %
    band); ``study_actuated.png``, ``study_force.png``: every actuated joint and its effort;
    ``study_matching_error.png``: ``‖e‖_{P_m}`` with the settling band; ``study_weights.png``:
    weight norms relative to their start; ``study_tracking_band.png``: the tracking error band of
    every controller; ``study_settling.png``: the matching error's settling times. Only the paths
    that stayed up are drawn; a controller none of whose paths stayed up is left out.
    """
    folder = Path(folder)
    names = b.design.robot.joint_names
    n_a = len(names) - 1
    target = b.design.reference.target.function()
    out = []
    standing = {}
    for key, p in study.paths.items():
        up = np.isnan(study.metrics[key].fell_at)
        if up.any():
            standing[key] = up
    if not standing:
        return out
    t = next(iter(study.paths.values())).t
    step = max(1, len(t) // 2000)  # thin to ~2000 points per curve
    ts, tp = t[::step], t[:-1][::step]
    q_bd = np.array([float(target(tk)[0]) for tk in ts])
    unit_b = "rad" if b.design.robot.links[-1].is_revolute else "m"

    def rows(key, values):
        return values[standing[key]]

    def figure_for(heading, ylabel, draw, name):
        figure, axis = plt.subplots(figsize=(8, 3.6))
        draw(axis)
        axis.set_ylabel(ylabel)
        _finish(figure, [axis], [heading], f"{b.design.name}: {title}")
        path = folder / f"{prefix}_{name}"
        _save(figure, path, files)
        out.append(path)

    if "honn" in standing:
        def pole(axis):
            axis.plot(ts, q_bd, "k--", linewidth=1.0,
                      label=f"target q_bd = {b.design.reference.target.text}")
            _band(axis, ts, rows("honn", study.paths["honn"].x[:, ::step, n_a]), "honn",
                  study.labels["honn"])
        figure_for(f"{names[-1]} against its target", f"{names[-1]} ({unit_b})", pole,
                   "pole.png")

    def actuated(values_of, times):
        def draw(axis):
            for key in standing:
                for j in range(n_a):
                    suffix = f", {names[j]}" if n_a > 1 else ""
                    _band(axis, times, rows(key, values_of(study.paths[key], j)), key,
                          study.labels[key] + suffix)
        return draw

    units = ", ".join(f"{name} ({'m' if link.joint == 'prismatic' else 'rad'})"
                      for name, link in zip(names, b.design.robot.links[:-1]))
    figure_for("actuated joints", units, actuated(lambda p, j: p.x[:, ::step, j], ts),
               "actuated.png")
    efforts = ", ".join(f"{name} ({'N' if link.joint == 'prismatic' else 'N·m'})"
                        for name, link in zip(names, b.design.robot.links[:-1]))
    figure_for("actuator effort", efforts, actuated(lambda p, j: p.tau[:, ::step, j], tp),
               "force.png")

    matched = [k for k in ("honn", "model") if k in standing
               and study.paths[k].signals is not None]
    if matched:
        def matching(axis):
            for key in matched:
                e = rows(key, study.paths[key].signal("e")[:, ::step])
                norm = np.sqrt(np.einsum("pti,ij,ptj->pt", e, b.controller.P_m, e))
                _band(axis, tp, norm, key, study.labels[key])
            axis.axhline(study.scenario.band, color="k", linestyle=":", linewidth=1.0,
                         label=f"settling band {study.scenario.band:g}")
            axis.set_yscale("log")
        figure_for("matching error ‖e‖_Pm of (33)", "‖e‖_Pm = sqrt(eᵀ P_m e)", matching,
                   "matching_error.png")

    if "honn" in standing and study.paths["honn"].signals is not None:
        def weights(axis):
            norms = rows("honn", study.paths["honn"].signal("weight_norms"))
            for j, label in enumerate(("W_K", "W_L", "W_T", "W_G", "W_v")):
                change = np.abs(norms[:, ::step, j] - norms[:, :1, j])
                axis.plot(tp, np.median(change, axis=0), label=f"|‖{label}‖ - ‖{label}(0)‖|")
            axis.set_yscale("symlog", linthresh=1e-6)
        figure_for(f"weight norms: change from the initial weights (median of "
                   f"{int(standing['honn'].sum())} paths)",
                   "|‖W‖ - ‖W(0)‖| (each block in its gain's units)", weights, "weights.png")

    if study.learning:
        # one panel per adaptive controller (an ablation study has six), the five blocks in each
        keys = list(study.learning)
        figure, axes = plt.subplots(len(keys), 1, sharex=True, sharey=True,
                                    figsize=(8, 1.6 + 1.7 * len(keys)), squeeze=False)
        axes = axes[:, 0]
        for axis, key in zip(axes, keys):
            le = study.learning[key]
            for j, block in enumerate(("K", "L", "T", "G", "v")):
                axis.plot(le.t, le.median(block), color=f"C{j}", label=f"{block}̂")
            axis.set_yscale("log")
            axis.set_ylabel("relative error")
        _finish(figure, list(axes), [study.labels[k] for k in keys],
                f"{b.design.name}: {title}, learned gains: relative RMS distance from the true "
                "plant's ideal gains over the operating region (median over paths; 1 = zero "
                "weights)")
        path = folder / f"{prefix}_learning.png"
        _save(figure, path, files)
        out.append(path)

    figure, axes = plt.subplots(len(standing), 1, sharex=True, sharey=True,
                                figsize=(8, 1.8 + 1.6 * len(standing)), squeeze=False)
    axes = axes[:, 0]
    lo, hi = study.scenario.window
    for axis, key in zip(axes, standing):
        _band(axis, ts, rows(key, study.paths[key].x[:, ::step, n_a]) - q_bd, key,
              study.labels[key])
        axis.axvspan(t[0] + lo, t[0] + hi, color="k", alpha=0.05)
        axis.set_ylabel(f"q_b - q_bd ({unit_b})")
    _finish(figure, list(axes), [study.labels[k] for k in standing],
            f"{b.design.name}: {title}, tracking error q_b - q_bd, paths that stayed up "
            "(grey: evaluation window)")
    path = folder / f"{prefix}_tracking_band.png"
    _save(figure, path, files)
    out.append(path)

    settling = {k: rows(k, study.metrics[k].settling) for k in matched
                if study.metrics[k].settling is not None}
    settling = {k: v[~np.isnan(v)] for k, v in settling.items()}
    settling = {k: v for k, v in settling.items() if v.size}
    if settling:
        figure, axis = plt.subplots(figsize=(8, 3.2))
        for key, values in settling.items():
            axis.hist(values, bins=20, alpha=0.6, color=COLOURS[key], label=study.labels[key])
        axis.set_xlabel(f"settling time of ‖e‖_Pm into {study.scenario.band:g} (s)")
        axis.set_ylabel("paths")
        axis.grid(True, alpha=0.3)
        axis.legend(fontsize=8)
        figure.suptitle(f"{b.design.name}: {title}, finite-time attractiveness, measured")
        figure.set_layout_engine("constrained")
        path = folder / f"{prefix}_settling.png"
        _save(figure, path, files)
        out.append(path)
    return out


def read_demo_csv(csv_path: str | os.PathLike, names) -> np.ndarray:
    """The rows of a CSV written by the generated demo of a design whose joints are ``names``
    (``robot.joint_names``, the passive joint last; the columns of
    :func:`~pjnn_sym.deploy.demo_columns`), or a named error: not readable, empty, another
    header, a short or non-numeric row, time not rising."""
    field = "csv"
    columns = demo_columns(names)
    valid = (f"the CSV the demo of this design writes (make -C generated/<name> check): a header "
             f"{','.join(columns[:3])},... of {len(columns)} columns, then numeric rows")
    try:
        text = Path(csv_path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise ValidationError(field, f"{str(csv_path)!r} cannot be read "
                              f"({getattr(error, 'strerror', None) or error})", valid) from None
    lines = text.splitlines()
    if not lines:
        raise ValidationError(field, f"{str(csv_path)!r} is empty", valid)
    if lines[0].strip().split(",") != columns:
        raise ValidationError(field, f"{str(csv_path)!r} has the header {lines[0][:60]!r}", valid)
    rows = []
    for number, line in enumerate(lines[1:], start=2):
        try:
            row = [float(v) for v in line.split(",")]
        except ValueError:
            row = []
        if len(row) != len(columns) or not all(np.isfinite(row)):
            raise ValidationError(field, f"{str(csv_path)!r} line {number} is {line[:60]!r}",
                                  valid)
        rows.append(row)
    if not rows:
        raise ValidationError(field, f"{str(csv_path)!r} has a header but no rows", valid)
    data = np.array(rows)
    if np.any(np.diff(data[:, 0]) <= 0):
        raise ValidationError(field, f"{str(csv_path)!r}: the time column does not rise", valid)
    return data


def demo_plot(csv_path: str | os.PathLike, b: Build, out: str | os.PathLike,
              files: dict | None = None) -> Path:
    """``plots/c_demo.png`` from the C demo's CSV: the passive joint against its target, the
    actuated joints and the effort (written to ``out``, or into ``files``, see :func:`_save`)."""
    names = b.design.robot.joint_names
    data = read_demo_csv(csv_path, names)
    n = len(names)
    t = data[:, 0]
    target = b.design.reference.target.function()
    figure, axes = plt.subplots(3, 1, sharex=True, figsize=(8, 7))
    axes[0].plot(t, [float(target(tk)[0]) for tk in t], "k--", linewidth=1.0,
                 label=f"target {b.design.reference.target.text}")
    axes[0].plot(t, data[:, n], label=f"{names[-1]} (C demo)")
    for j in range(n - 1):
        axes[1].plot(t, data[:, 1 + j], label=names[j])
        axes[2].plot(t, data[:, 1 + 2 * n + j], label=f"tau {names[j]}")
    links = b.design.robot.links
    axes[0].set_ylabel(f"{names[-1]} ({'rad' if links[-1].is_revolute else 'm'})")
    axes[1].set_ylabel(", ".join(f"{names[j]} ({'rad' if links[j].is_revolute else 'm'})"
                                 for j in range(n - 1)))
    axes[2].set_ylabel(", ".join(f"{names[j]} ({'N·m' if links[j].is_revolute else 'N'})"
                                 for j in range(n - 1)))
    _finish(figure, axes, ("passive joint", "actuated joints", "actuator effort"),
            f"{b.design.name}: the generated C closed loop ({Path(csv_path).name})")
    path = Path(out)
    _save(figure, path, files)
    return path
