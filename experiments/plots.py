"""The paper's figures as PNG (matplotlib, Agg backend): Fig. 8 (free-motion paths, top view),
Fig. 9 (deviation over time), Fig. 10 (contact force / moment over time)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import se3  # noqa: E402
from experiments.free_motion import DeviationSeries  # noqa: E402
from experiments.lockstep import Trajectory  # noqa: E402
from services.metrics import track_closest_alphas  # noqa: E402

STYLES = {"N4": "--", "C3": "--"}  # dashed: visible where they coincide with N3 / C1
COLORS = {"N1": "tab:red", "N2": "tab:orange", "N3": "tab:blue", "N4": "tab:green",
          "C1": "tab:red", "C2": "tab:orange", "C3": "tab:purple", "C4": "tab:green"}


def _path_points(line: se3.ConstraintLine, alphas: np.ndarray) -> np.ndarray:
    return np.array([line.pose_at(float(a))[:3, 3] for a in alphas])


def fig8_paths(
    runs: list[Trajectory], truth: se3.ConstraintLine, identified: se3.ConstraintLine | None,
    path: Path,
) -> Path:
    """Top view (x, y) of the TCP paths, the commands and the constraint paths."""
    fig, ax = plt.subplots(figsize=(6.0, 5.5))
    spans = [_alpha_span(truth, tr.position[::50]) for tr in runs]
    lo, hi = min(s[0] for s in spans), max(s[1] for s in spans)
    pad = 0.1 * (hi - lo)
    alphas = np.linspace(lo - pad, hi + pad, 200)
    gt = _path_points(truth, alphas)
    ax.plot(gt[:, 0], gt[:, 1], "k-", lw=3, alpha=0.25, label="constraint (ground truth)")
    if identified is not None:
        idp = _path_points(identified, alphas)
        ax.plot(idp[:, 0], idp[:, 1], "k--", lw=1, label="identified line")
    cmd = runs[0].command_pose[:, :3, 3]
    ax.plot(cmd[:, 0], cmd[:, 1], ":", color="grey", lw=1.2, label="operator command (N1 rec.)")
    for tr in runs:
        p = tr.position[::10]
        ax.plot(p[:, 0], p[:, 1], STYLES.get(tr.controller, "-"), color=COLORS.get(tr.controller),
                lw=1.4, label=tr.controller)
    ax.set_xlabel("x [m] (base)")
    ax.set_ylabel("y [m] (base)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title("Free motion, door r = 30 cm, detached (cf. paper Fig. 8)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def _alpha_span(line: se3.ConstraintLine, positions: np.ndarray) -> tuple[float, float]:
    """Range of the path parameter the positions' closest points cover (0 included)."""
    _, a = track_closest_alphas(line, positions)
    return min(float(a.min()), 0.0), max(float(a.max()), 0.0)


def fig9_deviation(series: list[DeviationSeries], path: Path) -> Path:
    """Position deviation from the ground-truth path over time, per controller."""
    fig, axes = plt.subplots(2, 1, figsize=(7.0, 5.5), sharex=True)
    for s in series:
        ls = STYLES.get(s.controller, "-")
        axes[0].plot(s.t, s.truth_mm, ls, color=COLORS.get(s.controller), lw=1.2,
                     label=s.controller)
        if s.identified_mm is not None:
            axes[1].plot(s.t, s.identified_mm, ls, color=COLORS.get(s.controller), lw=1.2,
                         label=s.controller)
    axes[0].set_ylabel("deviation, ground truth [mm]")
    axes[1].set_ylabel("deviation, identified [mm]")
    axes[1].set_xlabel("t [s]")
    axes[0].set_title("Free motion: TCP deviation from the constraint (cf. paper Fig. 9)")
    for a in axes:
        a.grid(alpha=0.3)
        if a.get_legend_handles_labels()[0]:
            a.legend(fontsize=8, ncol=4)
    return _save(fig, path)


def fig10_contact(runs_by_scene: dict[str, list[Trajectory]], path: Path) -> Path:
    """|f| (top row) and |n| (bottom row) over time; one column per scene."""
    scenes = list(runs_by_scene)
    fig, axes = plt.subplots(2, len(scenes), figsize=(4.2 * len(scenes), 6.0), squeeze=False)
    for j, scene in enumerate(scenes):
        for tr in runs_by_scene[scene]:
            f = np.linalg.norm(tr.wrench[:, :3], axis=1)
            n = np.linalg.norm(tr.wrench[:, 3:], axis=1)
            c, ls = COLORS.get(tr.controller), STYLES.get(tr.controller, "-")
            axes[0, j].plot(tr.t, f, ls, color=c, lw=0.9, label=tr.controller)
            axes[1, j].plot(tr.t, n, ls, color=c, lw=0.9, label=tr.controller)
            for ev in tr.events:
                if ev.kind == "protective_stop":
                    axes[0, j].axvline(ev.t, color=c, ls="--", lw=0.8)
        axes[0, j].set_title(scene)
        axes[0, j].set_ylabel("|f| [N]")
        axes[1, j].set_ylabel("|n| [Nm]")
        axes[1, j].set_xlabel("t [s]")
        axes[0, j].axhline(30.0, color="k", ls=":", lw=0.8)
        axes[1, j].axhline(15.0, color="k", ls=":", lw=0.8)
        for a in axes[:, j]:
            a.grid(alpha=0.3)
            a.legend(fontsize=7, ncol=4)
    fig.suptitle("Interaction: contact force / moment (cf. paper Fig. 10); dotted: haptic "
                 "threshold; dashed: protective stop", fontsize=10)
    return _save(fig, path)


def _save(fig: plt.Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
