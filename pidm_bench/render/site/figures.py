"""The site's figures, drawn with matplotlib as static SVG: the site opens offline, from
disk, with no script library or CDN, and an SVG stays sharp at any screen width.

Each function takes plain data (prepared by the page that shows it) and a path, writes one
SVG and returns its path. Choices that hold for every figure: text stays text in the SVG
(it scales and can be searched), the files carry no date and fixed ids (re-rendering the
same results rewrites the same bytes), every axis is labelled with its unit, and a method
has the same colour in every figure (``method_colors``). Box plots and bars list methods
top to bottom by rank, with labels on the vertical axis, where long names stay readable on
a phone.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from pidm_bench.core.errors import BenchError
from pidm_bench.data.generate import DT
from pidm_bench.render.formats import PAPER_METHOD

MATPLOTLIB_MISSING = (
    "the leaderboard site draws its figures with matplotlib, which is not installed: "
    "pip install matplotlib (or reinstall pidm-bench, which depends on it)"
)
TRUTH, OBSERVED = "#222222", "#000000"
_STYLE = {
    "svg.fonttype": "none",
    "svg.hashsalt": "pidm-bench",
    "font.size": 9,
    "axes.titlesize": 10,
    "axes.grid": True,
    "grid.color": "#e4e4e8",
    "grid.linewidth": 0.6,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "legend.fontsize": 8,
    "legend.frameon": False,
}


@cache
def pyplot() -> Any:
    """matplotlib's pyplot on the file-only backend, styled for the site; a BenchError naming
    the fix where matplotlib cannot be imported."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:
        raise BenchError(MATPLOTLIB_MISSING) from exc
    plt.rcParams.update(_STYLE)
    return plt


# One colour per method, each of contrast at least 3:1 against the figures' white (WCAG 2.1
# non-text contrast) and none near the truth's black; the paper's method has a colour of its
# own, outside the palette, and is drawn heavier (``emphasised``).
PALETTE = (
    "#0072b2", "#d55e00", "#00875a", "#7b3fa0", "#b8860b", "#1f9bb5", "#a0522d", "#5a7d1a",
    "#ae3ec9", "#6d6875", "#008b8b", "#3b5bdb", "#8c6d00", "#e8590c", "#2f9e44",
)  # fmt: skip
PAPER_COLOR = "#c8102e"
BACKGROUND = "#ffffff"


def method_colors(methods: Sequence[str], marked: str = PAPER_METHOD) -> dict[str, str]:
    """One colour per method, by name (the same method keeps its colour whatever its rank):
    ``marked`` (the paper's method) gets ``PAPER_COLOR``, the others ``PALETTE`` in the
    order of their names (repeating past its end)."""
    others = sorted(m for m in methods if m != marked)
    colors = {m: PALETTE[i % len(PALETTE)] for i, m in enumerate(others)}
    return colors | ({marked: PAPER_COLOR} if marked in methods else {})


def emphasised(colors: dict[str, Any], method: str) -> bool:
    """Whether ``method`` is the one a figure draws heavier (the paper's: its own colour)."""
    return colors.get(method) == PAPER_COLOR


def _bold_ticks(ticks: Any, names: Sequence[str], colors: dict[str, Any]) -> None:
    """The tick label of the paper's method in bold and in its colour."""
    for tick, m in zip(ticks, names, strict=False):
        if emphasised(colors, m):
            tick.set(fontweight="bold", color=PAPER_COLOR)


def _plain_log(axis: Any) -> None:
    """Ticks of a log or symlog axis as plain numbers (0.5, 1, 2, 5, 10), not powers of ten;
    on a log axis 1-2-5 steps where it spans under three decades, decades otherwise."""
    from matplotlib import ticker

    axis.set_major_formatter(ticker.FuncFormatter(lambda v, _: f"{v:g}"))
    if axis.get_scale() != "log":  # symlog keeps its own ticks
        return
    low, high = axis.get_view_interval()
    decades = np.log10(high / low) if low > 0 else np.inf
    axis.set_major_locator(ticker.LogLocator(subs=(1.0, 2.0, 5.0) if decades < 3 else (1.0,)))
    axis.set_minor_formatter(ticker.NullFormatter())


def _save(fig: Any, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="svg", metadata={"Date": None})  # constrained layout: no "tight" pass
    pyplot().close(fig)
    return path


def boxplot(
    scores: dict[str, np.ndarray],
    labels: dict[str, str],
    colors: dict[str, Any],
    floor: float | None,
    title: str,
    path: Path,
) -> Path:
    """Per-trial RMSE of each method of one condition, one box per method in the order of
    ``scores`` (best rank first, at the top), the median as a bar and the mean as a dot, the
    interpolation floor (the better interpolation's mean) as a dashed line."""
    plt = pyplot()
    methods = list(scores)
    fig, ax = plt.subplots(figsize=(6.4, 1.1 + 0.34 * len(methods)), layout="constrained")
    data = [v[np.isfinite(v) & (v >= 0)] for v in scores.values()]
    positive = np.concatenate([d[d > 0] for d in data] or [np.empty(0)])
    # a perfect trial (RMSE 0) has no place on a log axis, and a board of them left it with
    # nothing to scale: then the axis is linear up to the smallest positive score
    perfect = any((d == 0).any() for d in data)
    boxes = ax.boxplot(
        data,
        orientation="horizontal",
        patch_artist=True,
        showmeans=True,
        widths=0.6,
        manage_ticks=False,
        medianprops={"color": "#111111", "linewidth": 1.4},
    )
    for patch, m in zip(boxes["boxes"], methods, strict=True):
        heavy = emphasised(colors, m)
        patch.set(
            facecolor=colors[m], alpha=0.75 if heavy else 0.55, edgecolor="#111111" if heavy else "#333333"
        )
        patch.set_linewidth(2.0 if heavy else 1.0)
    for mean in boxes["means"]:
        mean.set(marker="o", markerfacecolor="white", markeredgecolor="#111111", markersize=4)
    ax.set_yticks(range(1, len(methods) + 1), [labels[m] for m in methods])
    _bold_ticks(ax.get_yticklabels(), methods, colors)
    ax.invert_yaxis()
    if perfect:
        ax.set_xscale("symlog", linthresh=float(positive.min()) if positive.size else 1.0)
    else:
        ax.set_xscale("log")
    _plain_log(ax.xaxis)
    if floor is not None and np.isfinite(floor):
        ax.axvline(floor, color="#888888", linestyle="--", linewidth=1)
        ax.annotate(
            "interpolation floor",
            (floor, 1.0),
            xycoords=("data", "axes fraction"),
            xytext=(3, -2),
            textcoords="offset points",
            va="top",
            fontsize=7,
            color="#555555",
        )
    scale = "symmetric log scale, linear near 0" if perfect else "log scale"
    ax.set_xlabel(f"RMSE per trial (physical units, {scale}; a failed trial scores 999)")
    ax.set_ylabel("method, best rank at the top")
    ax.set_title(title)
    return _save(fig, path)


def lyapunov_bars(
    values: dict[str, dict[str, float]],
    truth: dict[str, float],
    labels: dict[str, str],
    colors: dict[str, Any],
    title: str,
    path: Path,
) -> Path:
    """The mean maximal Lyapunov exponent of each method's reconstructions per split
    (``values[split][method]``, methods in rank order), beside the truth's (a black line)."""
    plt = pyplot()
    splits = list(values)
    methods = list(next(iter(values.values()))) if values else []
    fig, axes = plt.subplots(
        1,
        len(splits),
        figsize=(3.4 * len(splits) + 1.4, 1.1 + 0.3 * len(methods)),
        squeeze=False,
        sharey=True,
        layout="constrained",
    )
    for ax, split in zip(axes[0], splits, strict=True):
        shown = [values[split].get(m, np.nan) for m in methods]
        bars = ax.barh(
            range(len(methods)), np.nan_to_num(shown), color=[colors[m] for m in methods], alpha=0.8
        )
        for bar, m in zip(bars, methods, strict=True):
            if emphasised(colors, m):
                bar.set(edgecolor="#111111", linewidth=1.6, alpha=1.0)
        if np.isfinite(truth.get(split, np.nan)):
            ax.axvline(truth[split], color=TRUTH, linewidth=1.5, label="the truth's (mean)")
        ax.set_yticks(range(len(methods)), [labels[m] for m in methods])
        _bold_ticks(ax.get_yticklabels(), methods, colors)
        ax.set_xlabel("maximal Lyapunov exponent (1 / time unit)")
        ax.set_title(f"{title}, {split.upper()}")
    axes[0][0].invert_yaxis()
    axes[0][0].set_ylabel("method, best rank at the top")
    handles, names = axes[0][0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, names, loc="outside upper right")
    return _save(fig, path)


@dataclass
class Trial:
    """One test trial to draw: ``times`` (L,), the true ``states`` (L, D), the observations
    ``y`` (L, D; NaN where unobserved), the state channel names, and each method's
    reconstruction (L, D)."""

    times: np.ndarray
    states: np.ndarray
    y: np.ndarray
    names: Sequence[str]
    reconstructions: dict[str, np.ndarray]


def trajectories(
    trial: Trial, labels: dict[str, str], colors: dict[str, Any], title: str, path: Path
) -> Path:
    """One row per method: a time series of the channel that varies most, and the phase
    portrait of the two that vary most, each reconstruction over the truth (black) and the
    observations (dots)."""
    plt = pyplot()
    a, b = np.argsort(-np.nanvar(trial.states, axis=0))[:2] if trial.states.shape[1] > 1 else (0, 0)
    methods = list(trial.reconstructions)
    fig, axes = plt.subplots(
        len(methods),
        2,
        figsize=(9.0, 0.8 + 1.75 * len(methods)),
        squeeze=False,
        width_ratios=[2.4, 1],
        layout="constrained",
    )
    for row, m in zip(axes, methods, strict=True):
        rec = trial.reconstructions[m]
        ts, phase = row
        width = 1.8 if emphasised(colors, m) else 1.2
        ts.plot(
            trial.times, trial.states[:, a], color=TRUTH, linewidth=0.7, linestyle=(0, (4, 2)), label="truth"
        )
        ts.plot(trial.times, rec[:, a], color=colors[m], linewidth=width, label="reconstruction")
        ts.plot(trial.times, trial.y[:, a], ".", color=OBSERVED, markersize=3, label="observations")
        ts.set_ylabel(trial.names[a])
        ts.set_title(labels[m], loc="left", color=colors[m], fontweight="bold")
        phase.plot(trial.states[:, a], trial.states[:, b], color=TRUTH, linewidth=0.5, alpha=0.6)
        phase.plot(rec[:, a], rec[:, b], color=colors[m], linewidth=0.6)
        phase.plot(trial.y[:, a], trial.y[:, b], ".", color=OBSERVED, markersize=2.5)
        phase.set_xlabel(trial.names[a])
        phase.set_ylabel(trial.names[b])
    axes[-1][0].set_xlabel(f"time t (time units; dt = {DT:g})")
    fig.legend(*axes[0][0].get_legend_handles_labels(), loc="outside upper right", ncols=3)
    fig.suptitle(title)
    return _save(fig, path)


def error_by_gap(
    curves: dict[str, tuple[np.ndarray, np.ndarray]],
    labels: dict[str, str],
    colors: dict[str, Any],
    title: str,
    path: Path,
) -> Path:
    """Mean error of each method against the distance to the nearest observation
    (``curves[method] = (distances, mean errors)``)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.6, 3.8), layout="constrained")
    for m, (distance, error) in curves.items():
        heavy = emphasised(colors, m)
        ax.plot(
            distance,
            error,
            marker=".",
            color=colors[m],
            label=labels[m],
            linewidth=2.4 if heavy else 1.2,
            zorder=3 if heavy else 2,
        )
    ax.set_yscale("log")
    _plain_log(ax.yaxis)
    ax.set_xlabel(f"steps to the nearest observation (dt = {DT:g})")
    ax.set_ylabel("RMS error over the channels (physical units, log)")
    ax.set_title(title)
    # beside the axes, not on the curves
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
    return _save(fig, path)


@dataclass
class Estimates:
    """Parameter estimates of one method on one split: true and estimated values per
    parameter."""

    method: str
    split: str
    truth: dict[str, np.ndarray]
    estimate: dict[str, np.ndarray]


def estimates(
    points: list[Estimates],
    ranges: dict[str, dict[str, tuple[float, float]]],
    labels: dict[str, str],
    colors: dict[str, Any],
    title: str,
    path: Path,
) -> Path:
    """Estimate against truth, one panel per parameter: each method's trials (circles ID,
    triangles OOD), the identity line, and the training range shaded (``ranges[param]
    [split] = (low, high)``; the midpoint of the ID range is the trivial estimate)."""
    plt = pyplot()
    names = list(ranges)
    fig, axes = plt.subplots(
        1, len(names), figsize=(3.3 * len(names), 3.9), squeeze=False, layout="constrained"
    )
    markers = {"id": "o", "ood": "^"}
    for ax, name in zip(axes[0], names, strict=True):
        low, high = ranges[name]["id"]
        ax.axhspan(low, high, color="#eeeeee", zorder=0, label="training (ID) range")
        for p in points:
            heavy = emphasised(colors, p.method)
            ax.scatter(
                p.truth[name],
                p.estimate[name],
                s=24 if heavy else 14,
                marker=markers.get(p.split, "o"),
                color=colors[p.method],
                edgecolor="#111111" if heavy else "none",
                linewidth=0.5,
                alpha=0.9 if heavy else 0.7,
                zorder=3 if heavy else 2,
                label=f"{labels[p.method]} {p.split.upper()}",
            )
        lo = min(r[0] for r in ranges[name].values())
        hi = max(r[1] for r in ranges[name].values())
        ax.plot([lo, hi], [lo, hi], color=TRUTH, linewidth=0.8, label="estimate = truth")
        ax.set_xlabel(f"true {name}")
        ax.set_ylabel(f"estimated {name}")
    handles, names_ = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, names_, loc="outside lower center", ncols=min(4, len(names_)))
    fig.suptitle(title)
    return _save(fig, path)


@dataclass
class Cost:
    """What one method costs and how well it does: mean seconds per reconstructed trajectory,
    mean seconds of a fit per system, mean rank over the conditions."""

    method: str
    reconstruct_seconds: float
    fit_seconds: float
    mean_rank: float


def accuracy_cost(costs: list[Cost], labels: dict[str, str], colors: dict[str, Any], path: Path) -> Path:
    """Mean rank against reconstruction and fit time, one point per method (better: up and
    to the left)."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(9.6, 4.0), sharey=True, layout="constrained")
    panels = (
        ("reconstruct_seconds", "reconstruction seconds per trajectory (log)", "log"),
        ("fit_seconds", "fit seconds per system (symmetric log: 0 = no fit)", "symlog"),
    )
    axes[0].invert_yaxis()  # (shared: both panels) before the labels are placed
    for ax, (attr, xlabel, scale) in zip(axes, panels, strict=True):
        drawn = [
            (getattr(c, attr), c)
            for c in costs
            if np.isfinite(getattr(c, attr))
            and np.isfinite(c.mean_rank)
            and (scale != "log" or getattr(c, attr) > 0)
        ]
        for x, c in drawn:
            heavy = emphasised(colors, c.method)
            ax.scatter(
                [x],
                [c.mean_rank],
                s=70 if heavy else 36,
                color=colors[c.method],
                edgecolor="#111111" if heavy else "none",
                zorder=4 if heavy else 3,
            )
        if drawn:  # (a log axis needs a positive value to show)
            ax.set_xscale(scale, **({"linthresh": 1.0} if scale == "symlog" else {}))
            _plain_log(ax.xaxis)
        ax.set_xlabel(xlabel)
        _labels(ax, [(x, c.mean_rank, labels[c.method], emphasised(colors, c.method)) for x, c in drawn])
    axes[0].set_ylabel("mean rank over the conditions (1 = best)")
    fig.suptitle("Accuracy against cost (up and to the left is better)")
    return _save(fig, path)


LABEL_POINTS = 8.0  # the font size of point labels (points)


def _labels(ax: Any, points: list[tuple[float, float, str, bool]]) -> None:
    """A label beside each point, moved down (with a leader line) past any label already
    placed that it would overlap: two methods at nearly the same place stay readable."""
    ax.autoscale_view()
    to_points = 72.0 / ax.figure.dpi
    placed: list[tuple[float, float, float, float]] = []  # boxes in display points
    height = LABEL_POINTS * 1.25
    for x, y, text, heavy in sorted(points, key=lambda p: (p[1], p[0])):
        px, py = (v * to_points for v in ax.transData.transform((x, y)))
        width = 0.6 * LABEL_POINTS * len(text)
        dy = 3.0
        while any(
            px + 4 < b[2] and b[0] < px + 4 + width and py + dy < b[3] and b[1] < py + dy + height
            for b in placed
        ):
            dy -= height
        placed.append((px + 4, py + dy, px + 4 + width, py + dy + height))
        ax.annotate(
            text,
            (x, y),
            xytext=(4, dy),
            textcoords="offset points",
            fontsize=LABEL_POINTS,
            fontweight="bold" if heavy else "normal",
            color=PAPER_COLOR if heavy else "#222222",
            arrowprops={"arrowstyle": "-", "color": "#888888", "linewidth": 0.6} if dy < 0 else None,
        )


def ablation_curve(
    curves: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]],
    setting: str,
    title: str,
    path: Path,
) -> Path:
    """Mean RMSE against the ablated ``setting``, one line per system with its 95% CI
    (``curves[system] = (values, means, lows, highs)``)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 3.8), layout="constrained")
    for system, (x, mean, low, high) in curves.items():
        errors = np.vstack([np.clip(mean - low, 0, None), np.clip(high - mean, 0, None)])
        ax.errorbar(x, mean, yerr=np.nan_to_num(errors), marker="o", capsize=3, label=system)
    ax.set_yscale("log")
    _plain_log(ax.yaxis)
    ax.set_xlabel(setting)
    ax.set_ylabel("mean RMSE, ID trials (physical units, log)")
    ax.set_title(title)
    ax.legend(loc="best", ncols=2)
    return _save(fig, path)


def critical_difference(
    mean_ranks: dict[str, float],
    groups: list[list[str]],
    cd: float,
    labels: dict[str, str],
    colors: dict[str, Any],
    title: str,
    path: Path,
) -> Path:
    """The critical-difference diagram, one row per method (best mean rank at the top): its
    mean rank as a dot with a bar of half the critical difference either side (two methods
    whose bars overlap are not told apart), and one vertical line per tied group on the
    right, spanning its methods."""
    plt = pyplot()
    methods = list(mean_ranks)
    k = len(methods)
    fig, ax = plt.subplots(figsize=(6.4, 1.2 + 0.32 * k), layout="constrained")
    for i, m in enumerate(methods):
        heavy = emphasised(colors, m)
        r = mean_ranks[m]
        ax.plot([r - cd / 2, r + cd / 2], [i, i], color=colors[m], linewidth=3.0 if heavy else 1.6, alpha=0.6)
        ax.plot([r], [i], "o", color=colors[m], markersize=7 if heavy else 5, markeredgecolor="#111111")
    right = k + 0.6
    for j, g in enumerate(groups):
        rows = [methods.index(m) for m in g]
        x = right + 0.35 * j
        ax.plot([x, x], [min(rows) - 0.2, max(rows) + 0.2], color="#333333", linewidth=2.2)
    ax.set_yticks(range(k), [labels.get(m, m) for m in methods])
    _bold_ticks(ax.get_yticklabels(), methods, colors)
    ax.set_ylim(k - 0.5, -0.5)
    ax.set_xlim(0.5, right + 0.35 * max(len(groups), 1))
    ax.set_xticks(range(1, k + 1))
    ax.set_xlabel(f"mean rank over the conditions (1 = best); bars: ± CD/2, CD = {cd:.2f}")
    ax.set_title(title)
    return _save(fig, path)
