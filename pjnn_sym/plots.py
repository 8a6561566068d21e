"""PNG plots of the offline design: the LQR tables and the passive-joint plan (matplotlib)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from .pipeline import Build  # noqa: E402


def _save(figure, path: Path) -> None:
    """Write a PNG atomically (temporary file in the same folder, then rename)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, staging = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".png", dir=path.parent)
    os.close(handle)
    try:
        figure.savefig(staging, dpi=110, metadata={"Software": None})
        os.replace(staging, path)
    finally:
        plt.close(figure)
        if os.path.exists(staging):
            os.remove(staging)


def _finish(figure, axes, titles, suptitle: str) -> None:
    """Titles, grids and legends of a stacked figure sharing its time axis."""
    for axis, title in zip(axes, titles):
        axis.set_title(title)
        axis.grid(True, alpha=0.3)
        axis.legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("t (s)")
    figure.suptitle(suptitle)
    figure.tight_layout()


def design_plots(b: Build, folder: str | os.PathLike) -> list[Path]:
    """``lqr_gains.png`` (K_d, C_d, F_η against t) and ``plan.png`` into ``folder``."""
    if b.lqr is None:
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
    _finish(figure, axes, ("K_d(t)  (22)", "C_d(t)  (22)", "F_η(t)  (22)"),
            f"{b.design.name}: finite-horizon LQR of the reference model")
    lqr_path = folder / "lqr_gains.png"
    _save(figure, lqr_path)

    figure, axes = plt.subplots(3, 1, sharex=True, figsize=(7, 7))
    axes[0].plot(plan.t, plan.q_bd, "k--", label=f"q_bd (target of {names[-1]})")
    axes[0].plot(plan.t, plan.q_b, label=f"{names[-1]} on the plan")
    for i in range(n_a):
        axes[1].plot(plan.t, plan.q_ad[:, i], label=f"q_ad {names[i]}")
        axes[2].plot(plan.t, plan.v[:, i], label=f"v* = q̈_ad {names[i]}")
    _finish(figure, axes, ("passive joint (45)", "planned actuated positions",
                           "planned accelerations v* (46)"),
            f"{b.design.name}: nominal noise-free plan")
    plan_path = folder / "plan.png"
    _save(figure, plan_path)
    return [lqr_path, plan_path]
