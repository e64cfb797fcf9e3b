"""A page per system (``systems/<system>.html``): what it is (parameters and ranges, the
dynamics card), how every method does on each split (the condition table and box plots by
rank), what a reconstruction looks like, where in the gaps between observations the error
grows, and how well the parameter estimators estimate.

The drawn trial is one trial shared by every method of the condition (the truth is the same
in each row, so rows compare): among the trials saved by the most methods, the one whose
RMSE is closest to each method's median, in log terms summed over the methods. It is a
typical trial for all of them, not the best or the worst of any.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

import pidm_bench.render.site.figures as figures
from pidm_bench.core.kinds import FAILED
from pidm_bench.data.api import load_test_set
from pidm_bench.data.splits import TEST_SPLITS
from pidm_bench.data.store import TestSet
from pidm_bench.render.aggregate import truth_mle
from pidm_bench.render.formats import HtmlTable, fmt
from pidm_bench.render.site.inputs import SiteInputs, nearest_observation, read_card, split_name
from pidm_bench.render.site.leaderboard import condition_table
from pidm_bench.render.site.page import (
    Block,
    Figure,
    Figures,
    Link,
    Links,
    Pre,
    Section,
    Table,
    Text,
    write_page,
)
from pidm_bench.render.tables import estimators
from pidm_bench.store.results import SCORE
from pidm_bench.systems import System, get_system

# distances to the nearest observation drawn only where this many steps have them
MIN_STEPS_PER_DISTANCE = 20

Saved = dict[str, dict[int, np.ndarray]]  # method -> trial -> reconstruction (L, D)


def write_system_page(inputs: SiteInputs, system: str, colors: dict[str, Any]) -> list[Path]:
    """The page of ``system`` and its figures; returns their paths."""
    sys_ = get_system(system)
    page = SystemPage(inputs, sys_, colors)
    sections = [page.parameters(), page.dynamics()]
    for split in inputs.splits(system):
        sections.append(page.results(split))
    sections.append(page.lyapunov())
    saved = {split: page.saved(split) for split in inputs.splits(system)}
    if any(saved.values()):
        for split, found in saved.items():
            sections += page.trial_sections(split, found)
    else:
        sections.append(Section("reconstructions", "Reconstructions", [Text(_unsaved(system, "all"))]))
    sections.append(page.estimates())
    intro = (
        f"{sys_.title}: {sys_.state_dim} state variables ({', '.join(sys_.state_names)}), parameters "
        f"{', '.join(sys_.param_names)}. Methods are ranked by mean RMSE on each split; the best value "
        "of each column is in bold."
    )
    path = write_page(
        inputs.out_dir,
        f"systems/{system}.html",
        sys_.title,
        sections,
        intro,
        [Link("leaderboard.html", "leaderboard")],
    )
    return [path, *page.written]


def _unsaved(system: str, split: str, methods: list[str] | None = None) -> str:
    """What the page says where the reconstructions of ``methods`` (None: of every method) were
    not saved, and the command that saves them."""
    lead = (
        f"No reconstructions of {system} were saved"
        if methods is None
        else f"The reconstructions of {', '.join(methods)} on {system} {split} were not saved"
    )
    return (
        f"{lead}. A run with --save-reconstructions writes them; it skips trials already recorded, so "
        f"give it a new results folder: pidm-bench run --method M --system {system} --split {split} "
        "--save-reconstructions --results NEW"
    )


class SystemPage:
    """The sections of one system's page; ``written`` collects the figures drawn."""

    def __init__(self, inputs: SiteInputs, system: System, colors: dict[str, Any]) -> None:
        self.inputs, self.system, self.colors = inputs, system, colors
        self.labels = inputs.labels
        self.written: list[Path] = []
        self._test_sets: dict[str, TestSet] = {}

    def _figure(self, path: Path, alt: str, caption: str) -> Figure:
        self.written.append(path)
        return Figure(path.relative_to(self.inputs.out_dir).as_posix(), alt, caption)

    def _figure_path(self, kind: str, split: str = "") -> Path:
        stem = "-".join(p for p in (kind, self.system.name, split) if p)
        return self.inputs.out_dir / "figures" / f"{stem}.svg"

    def test_set(self, split: str) -> TestSet:
        """The frozen test set the records of ``split`` were scored on (its truth, masks and
        observations), read once."""
        if split not in self._test_sets:
            protocol = str(self.inputs.trials(self.system.name, split)["protocol"].iloc[0])
            self._test_sets[split] = load_test_set(self.system.name, split, protocol)
        return self._test_sets[split]

    def parameters(self) -> Section:
        ranges = {split: self.system.ranges(split) for split in TEST_SPLITS}
        rows = [
            [
                name,
                *[f"[{fmt(float(r[j][0]), 3)}, {fmt(float(r[j][1]), 3)}]" for r in ranges.values()],
                fmt(float(self.system.canonical_params[j]), 4),
            ]
            for j, name in enumerate(self.system.param_names)
        ]
        table = HtmlTable(
            ["parameter", "ID range (training)", "OOD range", "canonical value"], rows, sortable=False
        )
        return Section("parameters", "Parameters", [Table(table)])

    def dynamics(self) -> Section:
        card = read_card(self.inputs.out_dir, self.system.name)
        name = self.system.name
        if card is None:
            missing = (
                f"No dynamics card for {name}: 'pidm-bench dynamics --system {name} --out OUT' writes it to "
                f"OUT/dynamics/{name}.json and .md, OUT being this site's folder."
            )
            return Section("dynamics", "Dynamics", [Text(missing)])
        blocks: list[Block] = []
        if card.spectrum:
            spectrum = HtmlTable(["exponent", "ours", "s.e.", "literature"], card.spectrum, sortable=False)
            blocks.append(Table(spectrum, ["Lyapunov spectrum at the canonical parameters (QR method)."]))
        if card.facts:
            blocks.append(
                Table(HtmlTable(["at the canonical parameters", "value"], card.facts, sortable=False))
            )
        if card.regimes:
            regimes = sorted({r for counts in card.regimes.values() for r in counts})
            rows = [
                [split_name(split), *[str(c.get(r, 0)) for r in regimes]] for split, c in card.regimes.items()
            ]
            blocks.append(
                Table(
                    HtmlTable(["test split", *regimes], rows, sortable=False),
                    ["Regime of each test trajectory, from its own Lyapunov spectrum."],
                )
            )
        if card.markdown:
            self.written.append(self.dynamics_page(blocks, card.markdown))
            blocks.append(Links([Link(f"dynamics/{name}.html", "the full dynamics card")]))
        return Section("dynamics", "Dynamics", blocks)

    def dynamics_page(self, blocks: list[Block], markdown: str) -> Path:
        """``dynamics/<system>.html``: the card's tables and the whole card as written (its
        Markdown, and the JSON and Markdown files beside it)."""
        name, out = self.system.name, self.inputs.out_dir
        files = [Link(f"dynamics/{name}.{ext}", f"{name}.{ext}") for ext in ("json", "md")]
        sections = [
            Section("summary", "At the canonical parameters and on the test trajectories", list(blocks)),
            Section("card", "The card", [Pre(markdown)]),
            Section("files", "Files", [Links([f for f in files if (out / f.href).is_file()])]),
        ]
        return write_page(
            out,
            f"dynamics/{name}.html",
            f"{self.system.title}: dynamics card",
            sections,
            "Lyapunov spectra (QR method) at the canonical parameters and of every test trajectory, and the "
            "regime each trajectory is in, as pidm-bench dynamics wrote them.",
            [Link(f"systems/{name}.html", self.system.title)],
        )

    def results(self, split: str) -> Section:
        name = self.system.name
        cond = self.inputs.condition(name, split)
        trials = self.inputs.trials(name, split)
        scores = {m: trials[trials.method == m][SCORE].to_numpy(dtype=float) for m in cond.method}
        floors = cond["floor_rmse"].dropna()
        path = figures.boxplot(
            scores,
            self.labels,
            self.colors,
            float(floors.iloc[0]) if len(floors) else None,
            f"{self.system.title}, {split_name(split)}: RMSE per trial",
            self._figure_path("box", split),
        )
        figure = self._figure(
            path,
            f"Box plots of the RMSE per trial of each method on {name} {split}, best rank at the top",
            "RMSE per trial, methods by rank (box: quartiles; whiskers: 1.5 IQR; dot: mean).",
        )
        return Section(
            f"results-{split}",
            f"Results, {split_name(split)}",
            [Table(condition_table(self.inputs, name, split)), Figures([figure])],
        )

    def lyapunov(self) -> Section:
        name = self.system.name
        splits = self.inputs.splits(name)
        order = list(self.inputs.condition(name, splits[0]).method)
        values = {}
        for split in splits:
            cond = self.inputs.condition(name, split).set_index("method")["mle_reconstruction"]
            values[split] = {m: float(cond.get(m, np.nan)) for m in order}
        truth = {split: truth_mle(self.inputs.stats, name, split) for split in splits}
        path = figures.lyapunov_bars(
            values, truth, self.labels, self.colors, self.system.title, self._figure_path("lyapunov")
        )
        figure = self._figure(
            path,
            f"Mean maximal Lyapunov exponent of each method's reconstructions on {name}, beside the truth's",
            "Rosenstein estimate of the maximal Lyapunov exponent on each reconstruction, mean over the "
            "trials, beside the same estimate on the truth.",
        )
        return Section("lyapunov", "Lyapunov exponents", [Figures([figure])])

    def saved(self, split: str) -> Saved:
        """Every saved reconstruction of the condition, by method (rank order) and trial."""
        out: Saved = {}
        columns = list(self.system.state_names)
        for method in self.inputs.condition(self.system.name, split).method:
            frame = self.inputs.reconstructions(method, self.system.name, split)
            if frame.empty:
                continue
            out[method] = {
                int(t): g.sort_values("step")[columns].to_numpy(dtype=float)
                for t, g in frame.groupby("trial")
            }
        return out

    def trial_sections(self, split: str, saved: Saved) -> list[Section]:
        """The drawn trial and the error against the distance to the nearest observation, from
        the reconstructions ``saved`` on ``split``."""
        name = self.system.name
        unsaved = [m for m in self.inputs.condition(name, split).method if m not in saved]
        note = [Text(_unsaved(name, split, unsaved))] if unsaved else []
        if not saved:
            return [Section(f"trial-{split}", f"A reconstruction, {split_name(split)}", note)]
        ts = self.test_set(split)
        trial = self.representative(split, saved)
        drawn = {m: trials[trial] for m, trials in saved.items() if trial in trials}
        path = figures.trajectories(
            figures.Trial(ts.times, ts.states[trial], ts.y[trial], self.system.state_names, drawn),
            self.labels,
            self.colors,
            f"{self.system.title}, {split_name(split)}, trial {trial}",
            self._figure_path("trial", split),
        )
        trial_figure = self._figure(
            path,
            f"Trial {trial} of {name} {split}: each method's reconstruction, the truth and the observations",
            f"Trial {trial}, typical for every method shown (its RMSE is near each method's median): a time "
            "series of the channel that varies most, and the phase portrait of the two that vary most; "
            "black: the truth, dots: the observations.",
        )
        gap = figures.error_by_gap(
            self.error_by_gap(ts, saved),
            self.labels,
            self.colors,
            f"{self.system.title}, {split_name(split)}: error between the observations",
            self._figure_path("gap", split),
        )
        gap_figure = self._figure(
            gap,
            f"Mean error of each method against the distance to the nearest observation on {name} {split}",
            "RMS error over the channels at each step, mean over every saved trial, against the number of "
            f"steps to the nearest observation (distances held by at least {MIN_STEPS_PER_DISTANCE} steps).",
        )
        return [
            Section(
                f"trial-{split}", f"A reconstruction, {split_name(split)}", [Figures([trial_figure]), *note]
            ),
            Section(
                f"gap-{split}",
                f"Error between the observations, {split_name(split)}",
                [Figures([gap_figure])],
            ),
        ]

    def representative(self, split: str, saved: Saved) -> int:
        """The trial drawn (see the module's docstring)."""
        trials = self.inputs.trials(self.system.name, split)
        scores = trials.set_index(["method", "trial"])[SCORE].astype(float)
        held = pd.Series([t for per in saved.values() for t in per]).value_counts()
        candidates = sorted(held[held == held.max()].index)

        def distance(trial: int) -> float:
            total = 0.0
            for method, per in saved.items():
                if trial in per and (method, trial) in scores.index:
                    mine = scores.loc[method]
                    total += abs(np.log(scores[(method, trial)]) - np.log(float(mine.median())))
            return total

        return int(min(candidates, key=distance))

    def error_by_gap(self, ts: TestSet, saved: Saved) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Per method: the distances to the nearest observation and the mean RMS error over the
        channels of the steps at each distance, over every saved trial."""
        curves = {}
        steps = ts.states.shape[1]  # every distance is below it
        for method, per in saved.items():
            sums, counts = np.zeros(steps + 1), np.zeros(steps + 1)
            for trial, rec in per.items():
                error = np.sqrt(np.mean((rec - ts.states[trial]) ** 2, axis=1))
                distance = nearest_observation(ts.mask[trial])
                ok = np.isfinite(error)
                sums += np.bincount(distance[ok], weights=error[ok], minlength=steps + 1)
                counts += np.bincount(distance[ok], minlength=steps + 1)
            shown = np.flatnonzero(counts >= MIN_STEPS_PER_DISTANCE)
            curves[method] = (shown, sums[shown] / counts[shown])
        return curves

    def estimates(self) -> Section:
        """Estimate against truth for each method whose records say it estimates parameters."""
        name = self.system.name
        records = [r for r in self.inputs.records if r["system"] == name]
        points = []
        for method in estimators(records):
            for split in self.inputs.splits(name):
                trials = self.inputs.trials(name, split)
                g = trials[(trials.method == method) & (trials.status != FAILED)]
                columns = [f"m.param_estimates.{p}" for p in self.system.param_names]
                if g.empty or any(c not in g for c in columns):
                    continue
                truth = self.test_set(split).params[g["trial"].to_numpy(dtype=int)]
                points.append(
                    figures.Estimates(
                        method,
                        split,
                        {p: truth[:, j] for j, p in enumerate(self.system.param_names)},
                        {
                            p: g[c].to_numpy(dtype=float)
                            for p, c in zip(self.system.param_names, columns, strict=True)
                        },
                    )
                )
        if not points:
            return Section("estimates", "Parameter estimates", [])
        ranges = {
            p: {split: tuple(self.system.ranges(split)[j]) for split in TEST_SPLITS}
            for j, p in enumerate(self.system.param_names)
        }
        path = figures.estimates(
            points,
            ranges,
            self.labels,
            self.colors,
            f"{self.system.title}: parameter estimates",
            self._figure_path("estimates"),
        )
        figure = self._figure(
            path,
            f"Estimated against true parameters of {name} for each parameter estimator",
            "Each trial's estimate against the true value (circles ID, triangles OOD); grey band: the "
            "training range, whose midpoint is the trivial estimate; on the diagonal the estimate is exact.",
        )
        return Section("estimates", "Parameter estimates", [Figures([figure])])
