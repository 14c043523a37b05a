"""Figures from computed results only: the paper's Figs. 2-4, sweeps, fronts.

Every function here consumes data (trajectories, or plain arrays the report extracted from
stored results) and draws; none computes or simulates. The simulate CLI and the demo call
:func:`plot_evaluations`; the study report calls the functions one by one with stored
trajectories (any object with ``time``, ``road`` and ``signals`` attributes will do).

A run is ``(label, trajectory)`` or ``(label, trajectory, style)``; ``style`` is an index
into the colour/linestyle cycle, so one controller keeps its look across the figures of a case.
"""
from __future__ import annotations

import os

from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from dobtune._files import temporary_beside

# Figures are matplotlib.figure.Figure objects saved through their own canvas (Agg for PNG, the
# PDF backend for PDF): no pyplot, no global figure state and no backend choice at import.

_STYLES = ["-", "--", ":", "-.", (0, (5, 1, 1, 1))]
_COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b"]
_MARKERS = ["o", "s", "^", "D", "v", "P"]


def _style(i):
    return {"linestyle": _STYLES[i % len(_STYLES)], "color": _COLORS[i % len(_COLORS)], "linewidth": 1.4}


def line_style(color, dash=None):
    """Colour from index ``color``; linestyle and marker from ``dash`` (default: same index).

    Parameters
    ----------
    color : int
    dash : int, optional

    Returns
    -------
    dict
        Keyword arguments for ``Axes.plot``.
    """
    d = color if dash is None else dash
    return {"color": _COLORS[color % len(_COLORS)], "linestyle": _STYLES[d % len(_STYLES)],
            "marker": _MARKERS[d % len(_MARKERS)], "linewidth": 1.4, "markersize": 5}


def _runs(runs):
    """Normalise runs to (label, trajectory, style index)."""
    out = []
    for i, run in enumerate(runs):
        label, tr = run[0], run[1]
        out.append((label, tr, run[2] if len(run) > 2 else i))
    return out


def _metadata(note, ext):
    if not note:
        return None
    if ext == "png":
        return {"Title": note.split("\n")[0], "Description": note, "Software": "dobtune"}
    return {"Title": note.split("\n")[0], "Subject": note, "Creator": "dobtune"}


def _save(fig, directory, stem, note=None):
    """Write ``stem.png`` and ``stem.pdf`` atomically (temporary name in the folder, rename).

    ``note`` (provenance) is printed under the axes and stored in the files' metadata.
    """
    os.makedirs(directory, exist_ok=True)
    if note:
        fig.text(0.01, -0.01, note, fontsize=6.5, color="0.35", ha="left", va="top")
    paths = []
    try:
        for ext in ("png", "pdf"):
            path = os.path.join(directory, f"{stem}.{ext}")
            fd, tmp = temporary_beside(path)
            os.close(fd)
            try:
                fig.savefig(tmp, dpi=150, bbox_inches="tight", format=ext,
                            metadata=_metadata(note, ext))
                os.replace(tmp, path)
            except BaseException:
                if os.path.exists(tmp):
                    os.unlink(tmp)
                raise
            paths.append(path)
    finally:
        fig.clear()
    return paths


def _subplots(*grid, figsize=None, **kw):
    """(figure, axes) as ``pyplot.subplots`` gives them, without pyplot's global state."""
    fig = Figure(figsize=figsize)
    return fig, fig.subplots(*grid, **kw)


def plot_responses(runs, directory, stem="responses", title="Bump response", note=None):
    """Fig. 2: body acceleration, body travel, suspension travel, wheel travel (2x2).

    Parameters
    ----------
    runs : list of (label, Trajectory) or (label, Trajectory, style index)
    directory : str
        Written as ``stem.png`` and ``stem.pdf``.
    title : str
    note : str, optional
        Provenance text printed under the figure and stored in its metadata.

    Returns
    -------
    list of str
        The written paths.
    """
    fig, axes = _subplots(2, 2, figsize=(10, 7), sharex=True)
    panels = [("acc", "body acceleration $\\ddot x_s$ [m/s$^2$]"), ("body", "body travel $x_s$ [m]"),
              ("travel", "suspension travel $x_s - x_w$ [m]"), ("wheel", "wheel travel $x_w$ [m]")]
    for ax, (key, ylabel) in zip(axes.flat, panels):
        for label, tr, k in _runs(runs):
            ax.plot(tr.time, tr.signals[key], label=label, **_style(k))
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("time t [s]")
    axes[0, 0].legend(loc="best", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, directory, stem, note)


def plot_estimates(runs, directory, stem="disturbance", title="Disturbance and its estimates", note=None):
    """Fig. 3: road disturbance d1 = d2 = r and the estimates of the observer-based designs.

    One panel per channel (d_hat1 above, d_hat2 below), the road drawn in both.

    Parameters
    ----------
    runs : list of (label, Trajectory) or (label, Trajectory, style index)
        Observer-based designs only (their ``dhat1`` and ``dhat2`` signals are drawn).
    directory, stem, title, note
        As in :func:`plot_responses`.

    Returns
    -------
    list of str
    """
    runs = _runs(runs)
    fig, axes = _subplots(2, 1, figsize=(8, 6), sharex=True)
    for j, ax in zip((1, 2), axes):
        if runs:
            tr0 = runs[0][1]
            ax.plot(tr0.time, tr0.road, color="black", linewidth=2.4, alpha=0.35,
                    label=f"road $d_{j} = r$")
        for label, tr, k in runs:
            ax.plot(tr.time, tr.signals[f"dhat{j}"], label=f"$\\hat d_{j}$, {label}", **_style(k))
        ax.set_ylabel(f"$d_{j}$ and $\\hat d_{j}$ [m]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("time t [s]")
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, directory, stem, note)


def plot_force(runs, directory, stem="force", title="Actuator force", note=None):
    """Fig. 4: the actuator force u of each controller.

    Parameters
    ----------
    runs : list of (label, Trajectory) or (label, Trajectory, style index)
    directory, stem, title, note
        As in :func:`plot_responses`.

    Returns
    -------
    list of str
    """
    fig, ax = _subplots(figsize=(8, 4))
    for label, tr, k in _runs(runs):
        ax.plot(tr.time, tr.signals["force"], label=label, **_style(k))
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("control force u [N]")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    return _save(fig, directory, stem, note)


def plot_sweep(lines, panels, xlabel, directory, stem="sweep", title="Sweep", note=None,
               categories=None):
    """Quantities against a swept value: one panel per quantity, one line per series.

    Parameters
    ----------
    lines : list of dict
        Each with ``label``, ``x`` (sequence), ``y`` ({panel key: sequence, NaN for gaps}),
        ``style`` (``Axes.plot`` keywords, e.g. from :func:`line_style`) and optionally
        ``flag`` (sequence of bool: points drawn with a red cross, e.g. infeasible designs).
    panels : list of (key, ylabel, reference)
        ``reference`` is a y value drawn as a dashed horizontal line (e.g. 0 for margins), or None.
    xlabel : str
    categories : list of str, optional
        Tick labels when x holds category indices.
    directory, stem, title, note
        As in :func:`plot_responses`.

    Returns
    -------
    list of str
    """
    fig, axes = _subplots(1, len(panels), figsize=(4.6 * len(panels), 4.2), squeeze=False)
    flagged = False
    for ax, (key, ylabel, ref) in zip(axes[0], panels):
        for ln in lines:
            ax.plot(ln["x"], ln["y"][key], label=ln["label"], **ln["style"])
            for x, y, f in zip(ln["x"], ln["y"][key], ln.get("flag") or ()):
                if f and y == y:
                    ax.plot([x], [y], "x", color="red", markersize=9, mew=2)
                    flagged = True
        if ref is not None:
            ax.axhline(ref, color="black", linewidth=0.8, linestyle="--", alpha=0.6)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        if categories:
            ax.set_xticks(range(len(categories)))
            ax.set_xticklabels(categories, rotation=30, ha="right", fontsize=7)
    handles, labels = axes[0][0].get_legend_handles_labels()
    if flagged:
        handles.append(Line2D([], [], marker="x", color="red", linestyle="none", mew=2))
        labels.append("infeasible (limits not met)")
    fig.suptitle(title)
    fig.tight_layout()
    fig.legend(handles, labels, loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=8, frameon=False)
    return _save(fig, directory, stem, note)


def pareto_front(x, y):
    """Mask of the non-dominated points when both x and y are minimised.

    Parameters
    ----------
    x, y : sequence of float

    Returns
    -------
    list of bool
    """
    pts = list(zip(x, y))
    return [not any((a <= xi and b <= yi) and (a < xi or b < yi) for a, b in pts) for xi, yi in pts]


def plot_pareto(series, directory, stem="pareto", title="Pareto front", note=None,
                xlabel="peak suspension travel $|x_s - x_w|_{\\max}$ [m]",
                ylabel="body acceleration RMS [m/s$^2$]"):
    """Objective against a constraint value, the non-dominated front of each series marked.

    Parameters
    ----------
    series : list of dict
        Each with ``label``, ``x``, ``y`` (sequences) and ``color`` (int index).
    directory, stem, title, note
        As in :func:`plot_responses`.
    xlabel, ylabel : str

    Returns
    -------
    list of str
    """
    fig, ax = _subplots(figsize=(7, 5))
    for s in series:
        st = line_style(s["color"])
        front = pareto_front(s["x"], s["y"])
        fx = sorted((x, y) for x, y, f in zip(s["x"], s["y"], front) if f)
        dom = [(x, y) for x, y, f in zip(s["x"], s["y"], front) if not f]
        ax.plot([p[0] for p in fx], [p[1] for p in fx], label=f"{s['label']}: non-dominated", **st)
        if dom:
            ax.plot([p[0] for p in dom], [p[1] for p in dom], linestyle="none", marker=st["marker"],
                    markerfacecolor="none", markeredgecolor=st["color"], markersize=6,
                    label=f"{s['label']}: dominated")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    return _save(fig, directory, stem, note)


def plot_evaluations(evaluations, directory):
    """All three figures for the realizable evaluations; returns the written paths."""
    good = [e for e in evaluations if e.realizable]
    runs = [(e.label, e.assessment.trajectory, i) for i, e in enumerate(good)]
    paths = plot_responses(runs, directory) + plot_force(runs, directory)
    est = [run for run, e in zip(runs, good) if e.loop.design.uses_observer]
    if est:
        paths += plot_estimates(est, directory)
    return paths


def plot_bars(categories, series, ylabel, directory, stem, title=None, note=None, reference=None):
    """Grouped bars: one group per category (scenario), one bar per series (design).

    Parameters
    ----------
    categories : list of str
    series : dict label -> {category: value}
    reference : dict category -> value, optional
        Drawn as black markers (e.g. the passive car).
    """
    import numpy as np

    fig, ax = _subplots(figsize=(max(6, 1.4 * len(categories) + 2), 4.2))
    n = max(len(series), 1)
    width = 0.8 / n
    x = np.arange(len(categories))
    hatches = ["", "//", "..", "xx", "\\\\"]
    for k, (label, vals) in enumerate(series.items()):
        ys = [vals.get(c, float("nan")) for c in categories]
        ax.bar(x - 0.4 + width * (k + 0.5), ys, width, label=label, color=_COLORS[k % len(_COLORS)],
               hatch=hatches[k % len(hatches)], edgecolor="black", linewidth=0.5)
    if reference:
        ys = [reference.get(c, float("nan")) for c in categories]
        ax.plot(x, ys, "k_", markersize=30, markeredgewidth=2, label="passive")
    ax.set_xticks(x)
    ax.set_xticklabels(categories, rotation=20, ha="right")
    ax.set_ylabel(ylabel)
    ax.set_xlabel("scenario")
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    if title:
        ax.set_title(title)
    if note:
        fig.text(0.01, 0.005, note, fontsize=6, alpha=0.7)
    fig.tight_layout()
    return _save(fig, directory, stem)


def plot_transmissibility(results, directory, stem="transmissibility", reference=None, note=None):
    """Log-log |H| from road height to body acceleration, Wk-weighted acceleration, suspension
    travel, tire load and force, the wheel-hop frequency marked.

    Parameters
    ----------
    results : list of Transmissibility
        (:func:`dobtune.analysis.frequency.transmissibility`), drawn in order.
    reference : Transmissibility, optional
        Drawn first in black (the passive car), when ``results`` does not contain it.
    """
    import numpy as np

    panels = [("acc", "body acceleration [m/s$^2$ per m]"),
              ("acc_wk", "Wk-weighted acceleration [m/s$^2$ per m]"),
              ("travel", "suspension travel [m per m]"), ("tire_load", "dynamic tire load [N per m]"),
              ("force", "actuator force [N per m]")]
    fig, axes = _subplots(3, 2, figsize=(10, 10), sharex=True)
    lines = ([(reference, {"color": "black", "linestyle": "-", "linewidth": 1.2})] if reference else [])
    lines += [(r, _style(i)) for i, r in enumerate(results)]
    for ax, (key, ylabel) in zip(axes.flat, panels):
        for r, style in lines:
            m = np.asarray(r.magnitude[key], dtype=float)
            if np.any(m > 0):  # the passive car has no force: nothing to draw on a log axis
                ax.loglog(r.frequency_hz, np.where(m > 0, m, np.nan), label=r.label, **style)
        f0 = (reference or results[0]).wheel_hop_hz
        ax.axvline(f0, color="0.5", linestyle=":", linewidth=1)
        ax.set_ylabel(ylabel)
        ax.grid(True, which="major", alpha=0.3)  # minor log grid lines cost seconds per panel
    axes[0, 0].text(f0, 0.02, f" wheel hop {f0:.2f} Hz", transform=axes[0, 0].get_xaxis_transform(),
                    fontsize=7, color="0.4")
    axes[0, 0].legend(loc="best", fontsize=8)
    axes.flat[-1].axis("off")
    for ax in axes[-1]:
        ax.set_xlabel("frequency f [Hz]")
    axes[1, 1].set_xlabel("frequency f [Hz]")
    axes[1, 1].xaxis.set_tick_params(labelbottom=True)
    fig.suptitle("Transmissibility from road height")
    fig.tight_layout()
    return _save(fig, directory, stem, note)
