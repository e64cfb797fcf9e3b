"""The observation grid (``pidm-bench sweep``): how each method fares as the protocol moves
away from the paper's one point. Renders a table per protocol, which method wins where (and
whether the win is significant), the partial-observation error on the observed and the
unobserved channels apart, and the figure of RMSE against observed fraction (one line per
method, a panel per system and noise level).

Every point compares methods on the same trials (the first ``GRID_TRIALS`` ID trials of
``pidm_bench.data.protocols``, observed under that protocol), so the comparisons are
paired; the paper's point obs10-noise05 is read from the official records' first
``GRID_TRIALS`` ID trials.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from pidm_bench.data.protocols import GRID_TRIALS, GRIDS, get_protocol
from pidm_bench.render.formats import MISSING, Section, mean_std, p_text, write_document
from pidm_bench.science.statistics import ALPHA, wilcoxon_paired
from pidm_bench.store.results import SCORE, latest, load_records, records_frame
from pidm_bench.systems import ALL_SYSTEM_NAMES, SYSTEM_NAMES, get_system

FRACTIONS = (0.02, 0.05, 0.10, 0.20)
NOISES = (0.01, 0.05, 0.10, 0.20)


def grid_frame(results_dir: Path, profile: str, systems: tuple[str, ...] = SYSTEM_NAMES) -> pd.DataFrame:
    """One row per method, system (of ``systems``), protocol and trial of the grid (ID, the
    first GRID_TRIALS)."""
    frame = latest(records_frame(load_records(results_dir, profile, protocol=None)))
    if frame.empty:
        return frame
    frame = frame[
        (frame.split == "id")
        & (frame.trial < GRID_TRIALS)
        & frame.protocol.isin(GRIDS["all"])
        & frame.system.isin(systems)
    ]
    return frame.reset_index(drop=True)


def _cell(g: pd.DataFrame, column: str = SCORE) -> str:
    if g.empty or column not in g or g[column].isna().all():
        return MISSING
    values = g[column].to_numpy(dtype=float)
    return mean_std(float(np.nanmean(values)), float(np.nanstd(values, ddof=1)), 3)


def _systems(frame: pd.DataFrame) -> list[str]:
    """The systems of ``frame``, in the suites' order."""
    return [s for s in ALL_SYSTEM_NAMES if s in set(frame.system)]


def protocol_section(frame: pd.DataFrame, protocol: str) -> Section:
    """Mean RMSE ± std per system (rows) and method (columns) under one protocol."""
    here = frame[frame.protocol == protocol]
    methods = sorted(here.method.unique())
    rows = [
        [
            get_system(system).title,
            *[_cell(here[(here.method == m) & (here.system == system)]) for m in methods],
        ]
        for system in _systems(frame)
    ]
    return Section(
        protocol,
        f"{protocol}: {get_protocol(protocol).describe()}",
        ["system", *methods],
        rows,
        [f"RMSE (paper scoring), mean ± std over the first {GRID_TRIALS} ID trials."],
    )


def winners(frame: pd.DataFrame) -> pd.DataFrame:
    """Per system and protocol: the method with the lowest mean RMSE, the runner-up, the
    paired Wilcoxon p of the two (a win with p >= ALPHA is not significant), and the best of
    the methods that are not handed the truth (``oracle`` False)."""
    rows = []
    for (system, protocol), g in frame.groupby(["system", "protocol"]):
        means = g.groupby("method")[SCORE].mean().sort_values()
        if len(means) < 2:
            continue
        best, second = means.index[0], means.index[1]
        a = g[g.method == best].set_index("trial")[SCORE]
        b = g[g.method == second].set_index("trial")[SCORE]
        common = a.index.intersection(b.index)
        p = wilcoxon_paired(a.loc[common].to_numpy(), b.loc[common].to_numpy())
        oracles = set(g.loc[g.oracle.fillna(False).astype(bool), "method"])
        fair = means[[m not in oracles for m in means.index]]
        # learned: a model with trainable parameters (the ensembles fit only a climatology)
        learned = set(g.loc[g["t.parameters"].notna(), "method"]) if "t.parameters" in g else set()
        best_learned = means[[m in learned for m in means.index]]
        rows.append(
            {
                "system": system,
                "protocol": protocol,
                "best": best,
                "best_rmse": float(means.iloc[0]),
                "second": second,
                "second_rmse": float(means.iloc[1]),
                "p": p,
                "best_without_truth": fair.index[0] if len(fair) else None,
                "best_without_truth_rmse": float(fair.iloc[0]) if len(fair) else float("nan"),
                "best_learned": best_learned.index[0] if len(best_learned) else None,
            }
        )
    return pd.DataFrame(rows)


def _significance(p: float) -> str:
    """The best-vs-second test as a cell: "p = 0.012", "not significant (p > 0.999)"."""
    text = p_text(p)
    phrase = f"p {text}" if text[0] in "<>" else f"p = {text}"
    return phrase if np.isfinite(p) and p < ALPHA else f"not significant ({phrase})"


def winners_section(frame: pd.DataFrame, table: pd.DataFrame) -> Section:
    rows = []
    for protocol in GRIDS["all"]:
        for system in _systems(frame):
            hit = table[(table.system == system) & (table.protocol == protocol)] if not table.empty else table
            if hit.empty:
                continue
            r = hit.iloc[0]
            fair = (
                MISSING
                if r.best_without_truth is None
                else f"{r.best_without_truth} ({r.best_without_truth_rmse:.3f})"
            )
            rows.append(
                [
                    protocol,
                    get_system(system).title,
                    f"{r.best} ({r.best_rmse:.3f})",
                    f"{r.second} ({r.second_rmse:.3f})",
                    _significance(r.p),
                    fair,
                ]
            )
    oracles = ", ".join(sorted(set(frame.loc[frame.oracle.fillna(False).astype(bool), "method"]))) or "none"
    return Section(
        "winners",
        "Which method wins where",
        [
            "protocol",
            "system",
            "best (mean RMSE)",
            "runner-up",
            "best vs runner-up (paired Wilcoxon)",
            "best without the truth",
        ],
        rows,
        [
            f"Over the first {GRID_TRIALS} ID trials; a win with p >= {ALPHA:g} is not significant: the two "
            "are not shown to differ, which is not a showing that they are equal."
        ],
        f"The lowest mean RMSE on each system under each protocol, oracles included (handed the true "
        f"parameters: {oracles}); the last column ranks only the methods that are not.",
    )


def _setting(protocol: str) -> str:
    parsed = get_protocol(protocol)
    return f"{100 * parsed.density:g}% observed" if parsed.kind == "full" else parsed.kind


_WINS = {
    "best_without_truth": ("wins", "the methods not handed the truth", "the non-oracle methods"),
    "best_learned": (
        "learned-wins",
        "the learned methods alone",
        "the learned methods (a model with trainable parameters)",
    ),
}


def wins_section(table: pd.DataFrame, column: str = "best_without_truth") -> Section:
    """How the ranking moves across the grid: per method, in how many of the (system, noise)
    cells at each observed fraction (and on the partial and irregular protocols) it is the
    best of the methods not handed the truth (``column`` 'best_without_truth') or of the
    learned methods ('best_learned')."""
    key, whose, among = _WINS[column]
    settings = list(dict.fromkeys(_setting(p) for p in GRIDS["all"]))
    rows = []
    fair = table.dropna(subset=[column]) if not table.empty and column in table else pd.DataFrame()
    if not fair.empty:  # a grid with one method has no comparisons
        fair = fair.assign(setting=[_setting(p) for p in fair.protocol])
        cells = fair.groupby("setting").size()
        counts = fair.groupby([column, "setting"]).size()
        methods = sorted(fair[column].unique(), key=lambda m: -counts[m].sum())
        rows = [
            [m, *[f"{counts.get((m, s), 0)} / {cells[s]}" if s in cells else MISSING for s in settings]]
            for m in methods
        ]
    return Section(
        key,
        f"How the ranking moves: wins of {whose}",
        ["method", *settings],
        rows,
        [
            f"A win: the lowest mean RMSE among {among} on one system under one protocol (each observed "
            f"fraction has 4 noise levels x {len(set(table.system)) if not table.empty else 0} systems; a "
            "method that skips a protocol is not counted "
            "there); whether a win is significant is in the 'which method wins where' table."
        ],
    )


def partial_section(frame: pd.DataFrame) -> Section:
    protocol = GRIDS["partial"][0]
    here = frame[frame.protocol == protocol]
    rows = []
    for system in _systems(frame):
        for method in sorted(here[here.system == system].method.unique()):
            g = here[(here.system == system) & (here.method == method)]
            rows.append(
                [
                    get_system(system).title,
                    method,
                    _cell(g),
                    _cell(g, "m.rmse_observed_channels"),
                    _cell(g, "m.rmse_unobserved_channels"),
                ]
            )
    return Section(
        "partial-channels",
        f"Partial observation ({protocol}): the observed and the unobserved channels apart",
        ["system", "method", "RMSE, all channels", "observed channels", "unobserved channels"],
        rows,
        ["Only methods that declare partial_observation run on this protocol; the others are skipped."],
    )


def grid_figure(frame: pd.DataFrame, path: Path) -> Path | None:
    """RMSE against observed fraction: a panel per system (rows) and noise level (columns),
    one line per method (log axes)."""
    from pidm_bench.render.site.figures import _plain_log, _save, method_colors, pyplot

    sparse = frame[frame.protocol.isin(GRIDS["sparsity-noise"])]
    if sparse.empty:
        return None
    plt = pyplot()
    parsed = {p: get_protocol(p) for p in sparse.protocol.unique()}
    sparse = sparse.assign(
        fraction=[parsed[p].density for p in sparse.protocol],
        noise=[parsed[p].noise_std for p in sparse.protocol],
    )
    methods = sorted(sparse.method.unique())
    colors = method_colors(methods)
    systems = _systems(sparse)
    fig, axes = plt.subplots(
        len(systems),
        len(NOISES),
        figsize=(2.6 * len(NOISES), 2.1 * len(systems)),
        squeeze=False,
        layout="constrained",
    )
    for i, system in enumerate(systems):
        for j, noise in enumerate(NOISES):
            ax = axes[i, j]
            panel = sparse[(sparse.system == system) & np.isclose(sparse.noise, noise)]
            for method in methods:
                curve = panel[panel.method == method].groupby("fraction")[SCORE].mean()
                if len(curve):
                    ax.plot(
                        100 * curve.index,
                        curve.to_numpy(),
                        marker="o",
                        ms=3,
                        lw=1.2,
                        color=colors[method],
                        label=method,
                    )
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_xticks([100 * f for f in FRACTIONS])
            _plain_log(ax.yaxis)
            ax.xaxis.set_major_formatter(plt.FuncFormatter(lambda v, _: f"{v:g}"))
            ax.xaxis.set_minor_formatter(plt.NullFormatter())  # the labelled ticks are the fractions
            if i == 0:
                ax.set_title(f"noise {noise:g}")
            if j == 0:
                ax.set_ylabel(f"{get_system(system).title}\nRMSE (physical units)")
            if i == len(systems) - 1:
                ax.set_xlabel("observed steps (%)")
    lines = {}
    for ax in axes.flat:
        handles, labels = ax.get_legend_handles_labels()
        lines.update(zip(labels, handles, strict=True))
    if lines:
        fig.legend(list(lines.values()), list(lines), loc="outside lower center", ncol=min(6, len(lines)))
    return _save(fig, path)


PREMISE_GRID = "grid_premise"


def write_grid(
    results_dir: Path,
    profile: str,
    out_dir: Path,
    *,
    systems: tuple[str, ...] = SYSTEM_NAMES,
    stem: str = "grid",
    title: str = "The observation grid",
) -> list[Path]:
    """``<stem>.{md,tex,html}`` and ``figures/<stem>_rmse.svg`` under ``out_dir``, of the
    grid's records on ``systems`` (the paper's five; the premise suite's is
    :data:`PREMISE_GRID`)."""
    frame = grid_frame(results_dir, profile, systems)
    if frame.empty:
        return write_document(
            out_dir,
            stem,
            title,
            [],
            ["No sweep results yet: run 'pidm-bench sweep --method M --grid all'."],
        )
    figure = grid_figure(frame, out_dir / "figures" / f"{stem}_rmse.svg")
    table = winners(frame)
    winning = winners_section(frame, table)
    if figure is not None:
        winning.figure = figure.relative_to(out_dir).as_posix()
    sections = [wins_section(table), wins_section(table, "best_learned"), winning, partial_section(frame)]
    sections += [protocol_section(frame, p) for p in GRIDS["all"] if (frame.protocol == p).any()]
    notes = [
        f"profile {profile}; the paper's point is obs10-noise05. Figure: mean RMSE against the observed "
        "fraction, a panel per system (rows) and noise level (columns), one line per method."
    ]
    return [
        *write_document(out_dir, stem, title, sections, notes),
        *([figure] if figure else []),
    ]
