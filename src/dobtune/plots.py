"""Figures like the paper's Figs. 2-4, drawn from computed trajectories only (matplotlib Agg)."""
from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

_STYLES = ["-", "--", ":", "-.", (0, (5, 1, 1, 1))]
_COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b"]


def _style(i):
    return {"linestyle": _STYLES[i % len(_STYLES)], "color": _COLORS[i % len(_COLORS)], "linewidth": 1.4}


def _save(fig, directory, stem):
    os.makedirs(directory, exist_ok=True)
    paths = []
    for ext in ("png", "pdf"):
        path = os.path.join(directory, f"{stem}.{ext}")
        tmp = path + ".tmp"
        fig.savefig(tmp, dpi=150, bbox_inches="tight", format=ext)
        os.replace(tmp, path)
        paths.append(path)
    plt.close(fig)
    return paths


def plot_responses(runs, directory, stem="responses"):
    """Fig. 2: body acceleration, body travel, suspension travel, wheel travel (2x2).

    Parameters
    ----------
    runs : list of (label, Trajectory)
    directory : str
        Written as ``stem.png`` and ``stem.pdf``.
    """
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
    panels = [("acc", "body acceleration $\\ddot x_s$ [m/s$^2$]"), ("body", "body travel $x_s$ [m]"),
              ("travel", "suspension travel $x_s - x_w$ [m]"), ("wheel", "wheel travel $x_w$ [m]")]
    for ax, (key, ylabel) in zip(axes.flat, panels):
        for i, (label, tr) in enumerate(runs):
            ax.plot(tr.time, tr.signals[key], label=label, **_style(i))
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("time t [s]")
    axes[0, 0].legend(loc="best", fontsize=8)
    fig.suptitle("Bump response")
    fig.tight_layout()
    return _save(fig, directory, stem)


def plot_estimates(runs, directory, stem="disturbance"):
    """Fig. 3: road disturbance d1 = d2 = r and the estimates of the observer-based designs."""
    fig, ax = plt.subplots(figsize=(8, 4))
    if runs:
        tr0 = runs[0][1]
        ax.plot(tr0.time, tr0.road, color="black", linewidth=2.2, alpha=0.4, label="road $d_1 = d_2 = r$")
    k = 0
    for label, tr in runs:
        for j in (1, 2):
            ax.plot(tr.time, tr.signals[f"dhat{j}"], label=f"$\\hat d_{j}$, {label}", **_style(k))
            k += 1
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("disturbance and estimate [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    return _save(fig, directory, stem)


def plot_force(runs, directory, stem="force"):
    """Fig. 4: the actuator force u of each controller."""
    fig, ax = plt.subplots(figsize=(8, 4))
    for i, (label, tr) in enumerate(runs):
        ax.plot(tr.time, tr.signals["force"], label=label, **_style(i))
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("control force u [N]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    return _save(fig, directory, stem)


def plot_evaluations(evaluations, directory):
    """All three figures for the realizable evaluations; returns the written paths."""
    runs = [(e.label, e.assessment.trajectory) for e in evaluations if e.realizable]
    paths = plot_responses(runs, directory) + plot_force(runs, directory)
    est = [(label, tr) for (label, tr), e in zip(runs, [e for e in evaluations if e.realizable])
           if e.loop.design.uses_observer]
    if est:
        paths += plot_estimates(est, directory)
    return paths
