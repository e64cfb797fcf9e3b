"""A page per method (``methods/<method>.html``): its card, read from its records (source,
package version, oracle or not, capabilities, the profile's configuration, where and how it
ran, its tuning studies, its cost), and its results on every condition.

Every fact comes from the records' provenance, timing and capabilities, so a plugin's
page says exactly what a built-in's does. Where the records of a method disagree (a
configuration tuned per system, two package versions), the page shows each value beside
the systems it holds for rather than picking one.
"""

from __future__ import annotations

import json
import math
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pidm_bench.render.formats import MISSING, HtmlTable, fmt, mean_std
from pidm_bench.render.guidance import HEADERS as GUIDANCE_HEADERS
from pidm_bench.render.guidance import NOTE as GUIDANCE_NOTE
from pidm_bench.render.guidance import guidance_rows
from pidm_bench.render.leaderboard import CONDITIONS, condition_rows
from pidm_bench.render.site.about import records_links
from pidm_bench.render.site.inputs import (
    SiteInputs,
    TuningStudy,
    condition_data,
    slug,
    split_name,
    tuning_studies,
)
from pidm_bench.render.site.leaderboard import system_href, without
from pidm_bench.render.site.page import Block, Figure, Figures, Link, Links, Section, Table, Text, write_page
from pidm_bench.store.results import tree_clean
from pidm_bench.systems import SYSTEM_NAMES, get_system


def write_method_page(inputs: SiteInputs, method: str, ablation: Figure | None) -> list[Path]:
    """The page of ``method`` (with its ablation curve, where it was ablated) and the tuning
    study files it links, copied into the site; returns their paths."""
    records = inputs.method_records(method)
    studies = tuning_studies(inputs.results_dir, method)
    copied = [_copy_study(inputs.out_dir, s) for s in studies]
    sections = [
        Section("card", "Card", [Table(HtmlTable(["field", "value"], card_rows(records), sortable=False))]),
        Section("configuration", f"Configuration ({inputs.profile} profile)", [configuration(records)]),
        Section("tuning", "Tuning", [tuning(studies, method, inputs.method_records(method))]),
        Section("cost", "Cost", [cost(inputs, method)]),
        Section("results", "Results on every condition", [results(inputs, method)]),
        Section("guidance", "Guidance health", guidance(inputs, method)),
        Section("estimates", "Parameter estimates", estimates(inputs, method)),
        Section("ablation", "Ablation", [Figures([ablation])] if ablation else []),
        Section("records", "Records", [Links(found)] if (found := records_links(inputs, method)) else []),
    ]
    oracle = " It is an oracle: it is handed the true parameters." if any(map(_oracle, records)) else ""
    intro = f"{method}: what it is, how it ran and how it did, from its {len(records)} records.{oracle}"
    path = write_page(
        inputs.out_dir,
        f"methods/{slug(method)}.html",
        inputs.labels[method],
        sections,
        intro,
        [Link("leaderboard.html", "leaderboard")],
    )
    return [path, *copied]


def _oracle(record: dict[str, Any]) -> bool:
    return bool(record.get("oracle")) or "oracle" in (record.get("capabilities") or [])


def _by_system(records: list[dict[str, Any]], value: Callable[[dict[str, Any]], Any]) -> str:
    """One value of every record, or each value with the systems it holds for."""
    found: dict[str, set[str]] = {}
    for r in records:
        found.setdefault(fmt(value(r)), set()).add(r["system"])
    if len(found) == 1:
        return next(iter(found))
    return "; ".join(f"{v} ({', '.join(sorted(s))})" for v, s in sorted(found.items()))


def _provenance(key: str) -> Callable[[dict[str, Any]], Any]:
    return lambda r: (r.get("provenance") or {}).get(key)


def _machine(record: dict[str, Any]) -> str:
    facts = (record.get("provenance") or {}).get("machine") or {}
    return ", ".join(f"{k} {v}" for k, v in facts.items() if k != "node")


_TREE = {True: "yes", False: "no (uncommitted changes)", None: "unknown"}
CARD: list[tuple[str, Callable[[dict[str, Any]], Any]]] = [
    ("registered method", lambda r: r.get("base_method") or r["method"]),
    ("source", _provenance("method_source")),
    ("package version", _provenance("method_version")),
    ("class version", _provenance("method_class_version")),
    ("oracle", lambda r: "yes: handed the true parameters" if _oracle(r) else "no"),
    ("capabilities", lambda r: ", ".join(r.get("capabilities") or []) or "none declared"),
    ("isolation", lambda r: r.get("isolation")),
    ("device", _provenance("device")),
    ("machine", _machine),
    ("suite version", _provenance("suite_version")),
    ("git commit", _provenance("git_commit")),
    ("committed tree", lambda r: _TREE[tree_clean(r)]),
    ("configuration hash", lambda r: r.get("config_hash")),
]


def card_rows(records: list[dict[str, Any]]) -> list[list[str]]:
    return [[name, _by_system(records, value)] for name, value in CARD]


def _setting(value: Any) -> str:
    """A configuration value as written in JSON (strings bare)."""
    return MISSING if value is None else value if isinstance(value, str) else json.dumps(value)


def configuration(records: list[dict[str, Any]]) -> Block:
    """The resolved configuration of the profile: one column, or one per system where the
    systems' configurations differ."""
    configs: dict[str, dict[str, Any]] = {}
    for r in records:  # the last record of a system: its latest configuration
        configs[r["system"]] = (r.get("provenance") or {}).get("config") or {}
    if not any(configs.values()):
        return Text("The records carry no configuration.")
    keys = sorted({k for c in configs.values() for k in c})
    distinct = {json.dumps(c, sort_keys=True, default=str) for c in configs.values()}
    if len(distinct) == 1:
        config = next(iter(configs.values()))
        return Table(
            HtmlTable(["setting", "value"], [[k, _setting(config.get(k))] for k in keys], sortable=False)
        )
    systems = [s for s in SYSTEM_NAMES if s in configs] + sorted(set(configs) - set(SYSTEM_NAMES))
    rows = [[k, *[_setting(configs[s].get(k)) for s in systems]] for k in keys]
    differ = [row[0] for row in rows if len(set(row[1:])) > 1]
    return Table(
        HtmlTable(["setting", *systems], rows, sortable=False),
        [f"The configuration differs between systems in {', '.join(differ)}."],
    )


def run_differs(study: TuningStudy, records: list[dict[str, Any]]) -> str:
    """How the configuration the records of the study's system ran with differs from the
    study's best trial: each setting the run changed, tuned value then the run's; "as tuned"
    where none differs; "—" where the records name no configuration."""
    configs = [
        (r.get("provenance") or {}).get("config")
        for r in records
        if r.get("system") == study.system and (r.get("provenance") or {}).get("config")
    ]
    if not configs or not study.overrides:
        return MISSING
    ran = configs[0]
    changed = [
        f"{key} {_setting(value)} tuned, {_setting(ran.get(key))} run"
        for key, value in study.overrides.items()
        if not _same(ran.get(key), value)
    ]
    return "differs: " + "; ".join(changed) if changed else "as tuned"


def _same(a: Any, b: Any) -> bool:
    """Two settings alike: numbers to three significant figures (a profile rounds what it
    took from a study), anything else exactly."""
    numbers = (int, float)
    if isinstance(a, numbers) and isinstance(b, numbers) and not isinstance(a, bool):
        return math.isclose(float(a), float(b), rel_tol=1e-3)
    return json.dumps(a) == json.dumps(b)


def _setting(value: Any) -> str:
    return f"{value:.3g}" if isinstance(value, float) else json.dumps(value)


def tuning(studies: list[TuningStudy], method: str, records: list[dict[str, Any]] | None = None) -> Block:
    if not studies:
        return Text(
            f"No tuning study of {method} beside the results (tuning/{method}-<system>.json; "
            f"pidm-bench tune --method {method} --system S writes one, for a method that declares a "
            "search space)."
        )
    rows, hrefs = [], []
    for s in studies:
        states = ", ".join(f"{k} {v}" for k, v in sorted(s.states.items()))
        finished = {True: "", False: " (not finished)", None: ""}[s.finished]
        ran = run_differs(s, records or [])
        rows.append([s.system, f"{s.trials}{finished}", states, s.best, fmt(s.score, 4), ran, s.path.name])
        hrefs.append([system_href(s.system), None, None, None, None, None, f"tuning/{s.path.name}"])
    headers = [
        "system",
        "trials",
        "states",
        "best trial",
        "validation score",
        "the run's configuration",
        "study",
    ]
    return Table(
        HtmlTable(headers, rows, {"validation score": "min"}, hrefs),
        [
            "Validation score: mean RMSE over held-out validation trials (never the test files).",
            "The run's configuration: the settings of the best trial the recorded run did not use (from "
            "the records' provenance), the tuned value beside the one that ran; a study is advice, and the "
            "method's configuration for the profile decides what runs.",
        ],
    )


def _copy_study(out_dir: Path, study: TuningStudy) -> Path:
    """The study's file in the site's tuning/ folder (copied unless it is already there)."""
    target = out_dir / "tuning" / study.path.name
    if target.resolve() != study.path.resolve():
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(study.path, target)
    return target


def cost(inputs: SiteInputs, method: str) -> Block:
    """Per system: fit time (and whether the model was fitted in the run or loaded), mean
    reconstruction time per trajectory, parameters and peak memory."""
    frame = inputs.frame[inputs.frame.method == method]
    rows, hrefs = [], []
    for system in inputs.systems:
        g = frame[frame.system == system]
        if g.empty:
            continue
        t = _values(g, "t.reconstruct_seconds")
        cached = _values(g, "t.fit_cached")
        rows.append(
            [
                system,
                fmt(_reduce(g, "t.fit_seconds", np.mean), 2),
                MISSING if not len(cached) else ("loaded" if cached.max() else "fitted in the run"),
                mean_std(
                    _reduce(g, "t.reconstruct_seconds", np.mean),
                    float(np.std(t, ddof=1)) if len(t) > 1 else np.nan,
                    3,
                ),
                _whole(_reduce(g, "t.parameters", np.max)),
                _whole(_reduce(g, "t.peak_memory_mb", np.max)),
            ]
        )
        hrefs.append([system_href(system), None, None, None, None, None])
    headers = ["system", "fit s", "model", "reconstruct s per trajectory", "parameters", "peak memory MB"]
    return Table(HtmlTable(headers, rows, hrefs=hrefs), ["Fit s: as measured when the model was fitted."])


def _values(g: pd.DataFrame, column: str) -> np.ndarray:
    """A column's recorded values (none where the records lack it)."""
    return g[column].dropna().to_numpy(dtype=float) if column in g else np.array([])


def _reduce(g: pd.DataFrame, column: str, how: Callable[[np.ndarray], Any]) -> float:
    values = _values(g, column)
    return float(how(values)) if len(values) else float("nan")


def _whole(value: float) -> str:
    return MISSING if not np.isfinite(value) else f"{value:.0f}"


def results(inputs: SiteInputs, method: str) -> Block:
    headers, rows = without(
        *condition_rows(inputs.stats[inputs.stats.method == method], inputs.reference), "method"
    )
    hrefs = [[system_href(r[0]) if j == 0 else None for j in range(len(r))] for r in rows]
    data = [condition_data(r[0], r[1]) for r in rows]
    rows = [[get_system(r[0]).title, split_name(r[1]), *r[2:]] for r in rows]  # named as the site names them
    total = inputs.stats.groupby(["system", "split"]).size()
    notes = [
        f"rank: among the {int(total.max())} methods of a condition; last column: paired Wilcoxon test "
        f"against {inputs.reference}, Holm-adjusted within the condition."
    ]
    return Table(HtmlTable(headers, rows, hrefs=hrefs, row_data=data), notes)


def guidance(inputs: SiteInputs, method: str) -> list[Block]:
    """How often the method's guidance was dropped, per system (only a method that counts it)."""
    rows = guidance_rows(inputs.frame[inputs.frame.method == method])
    if not rows:
        return []
    headers, rows = without(GUIDANCE_HEADERS, rows, "method")
    return [
        Table(
            HtmlTable(headers, rows, hrefs=[[system_href(r[0]), *[None] * (len(r) - 1)] for r in rows]),
            [GUIDANCE_NOTE],
        )
    ]


def estimates(inputs: SiteInputs, method: str) -> list[Block]:
    """Mean MAPE per parameter and condition beside the midpoint floor, for an estimator."""
    stats = inputs.stats[inputs.stats.method == method]
    names = sorted({c.split(".", 1)[1] for c in stats.columns if c.startswith("mape.")})
    rows, hrefs = [], []
    order = {c: i for i, c in enumerate(CONDITIONS)}
    for r in sorted(stats.itertuples(), key=lambda r: order.get((r.system, r.split), len(order))):
        for name in names:
            mape = float(stats.loc[r.Index, f"mape.{name}"])
            if not np.isfinite(mape):
                continue
            floor = float(stats.loc[r.Index].get(f"mape_midpoint.{name}", np.nan))
            mark = " ▽" if np.isfinite(floor) and mape > floor else ""
            rows.append([r.system, r.split, name, fmt(mape, 2) + mark, fmt(floor, 2)])
            hrefs.append([system_href(r.system), None, None, None, None])
    if not rows:
        return []
    headers = ["system", "split", "parameter", "MAPE % (mean)", "midpoint floor %"]
    notes = [
        "Midpoint floor: the MAPE of always answering the midpoint of the training range; ▽ an estimate no "
        "better than it. The system pages plot each trial's estimate against the truth."
    ]
    return [Table(HtmlTable(headers, rows, hrefs=hrefs), notes)]
