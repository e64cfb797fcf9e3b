"""What the scaling study's points say: a power-law trend per method x system x split
(RMSE = a * factor^b, least squares on log-log, with the slope's standard error), what the
trend implies at the paper's budget, the summary JSON, a markdown table and the SVG figure
(RMSE against the budget factor, log-log, one line per method x system, val and test)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from pidm_bench.tuning.scaling import SCALING_TABLE, VALIDATION, paper_multiples
from pidm_bench.tuning.study import _write_json

SUMMARY = "summary.json"
TABLE = "scaling.md"
FIGURE = "scaling.svg"


def fit_power_law(factors: list[float], values: list[float]) -> dict[str, Any]:
    """Least squares of log(value) on log(factor): ``a``, the slope ``b``, the slope's
    standard error (None with fewer than 3 points: no residual degrees of freedom) and the
    number of points. Needs two distinct factors and positive values."""
    x, y = np.log(np.asarray(factors, float)), np.log(np.asarray(values, float))
    if len(set(x.tolist())) < 2 or not np.all(np.isfinite(y)):
        raise ValueError("a power law needs two distinct factors and positive, finite values")
    sxx = float(np.sum((x - x.mean()) ** 2))
    b = float(np.sum((x - x.mean()) * (y - y.mean())) / sxx)
    intercept = float(y.mean() - b * x.mean())
    dof = len(x) - 2
    se = math.sqrt(float(np.sum((y - intercept - b * x) ** 2)) / dof / sxx) if dof > 0 else None
    return {"a": math.exp(intercept), "b": b, "b_se": se, "n": len(x)}


def trends(points: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One fitted trend per (method, system, split) with at least two factors."""
    groups: dict[tuple[str, str, str], dict[int, float]] = {}
    for p in points:
        groups.setdefault((p["method"], p["system"], p["split"]), {})[p["factor"]] = p["rmse"]
    out = []
    for (method, system, split), by_factor in sorted(groups.items()):
        if len(by_factor) < 2:
            continue
        factors = sorted(by_factor)
        fit = fit_power_law(factors, [by_factor[f] for f in factors])
        out.append({"method": method, "system": system, "split": split, "factors": factors, **fit})
    return out


def _slope(trend: dict[str, Any]) -> str:
    se = "no standard error from 2 points" if trend["b_se"] is None else f"+- {trend['b_se']:.2f}"
    return f"b = {trend['b']:.3f} ({se})"


def extrapolation(trend: dict[str, Any], multiples: dict[str, float], profile: str = "cpu") -> str:
    """One sentence: the paper's budget as a multiple of the base profile's (by the cost
    model, at its training multiple) and what the trend implies there, flagged as an
    extrapolation."""
    at = multiples["train"]
    value = trend["a"] * at ** trend["b"]
    return (
        f"{trend['method']} on {trend['system']} ({trend['split']}): the paper's setting is about "
        f"{multiples['train']:.0f}x the {profile} profile's training budget and {multiples['sample']:.0f}x "
        f"its sampling budget (cost model of pidm_bench.tuning.scaling); the trend "
        f"RMSE = {trend['a']:.3g} * factor^b, {_slope(trend)}, fitted on factors "
        f"{', '.join(str(f) for f in trend['factors'])}, implies RMSE {value:.3g} at {at:.0f}x: an "
        f"extrapolation {at / max(trend['factors']):.0f} times beyond the largest factor measured, "
        "not a measurement."
    )


def summary(points: list[dict[str, Any]], profile: str = "cpu") -> dict[str, Any]:
    """The study's summary: points (without per-trial lists), trends, and one
    extrapolation per method x system (from the test trend, else the validation one)."""
    fitted = trends(points)
    multiples = {
        (m, s): paper_multiples(m, s, profile)
        for m, s in sorted({(p["method"], p["system"]) for p in points})
    }
    sentences = []
    for (method, system), mult in multiples.items():
        mine = [t for t in fitted if t["method"] == method and t["system"] == system]
        chosen = [t for t in mine if t["split"] != VALIDATION] or mine
        if chosen:
            sentences.append(
                {"method": method, "system": system, "text": extrapolation(chosen[0], mult, profile)}
            )
    keep = (
        "method",
        "system",
        "factor",
        "split",
        "trials",
        "rmse",
        "fitted",
        "fit_cpu_s",
        "fit_seconds",
        "reconstruct_cpu_s_per_trajectory",
        "reconstruct_wall_s_per_trajectory",
        "point_wall_s",
        "group_wall_s",
        "cost_multiples",
    )
    return {
        "profile_base": profile,
        "table": {m: {str(f): o for f, o in rows.items()} for m, rows in SCALING_TABLE[profile].items()},
        "paper_multiples": {f"{m}/{s}": v for (m, s), v in multiples.items()},
        "points": [{k: p.get(k) for k in keep} for p in points],
        "trends": fitted,
        "extrapolations": sentences,
    }


def markdown(result: dict[str, Any]) -> str:
    """The points as a table (RMSE by factor, one row per method x system x split), the
    trends and the extrapolation sentences."""
    factors = sorted({p["factor"] for p in result["points"]})
    rows: dict[tuple[str, str, str], dict[int, float]] = {}
    for p in result["points"]:
        rows.setdefault((p["method"], p["system"], p["split"]), {})[p["factor"]] = p["rmse"]
    slopes = {(t["method"], t["system"], t["split"]): t for t in result["trends"]}
    head = ["method", "system", "split", *(f"{f}x" for f in factors), "slope b"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * 3 + "---:|" * (len(factors) + 1)]
    for key, by_factor in sorted(rows.items()):
        cells = [f"{by_factor[f]:.4g}" if f in by_factor else "" for f in factors]
        trend = slopes.get(key)
        slope = "" if trend is None else _slope(trend)
        lines.append("| " + " | ".join([*key, *cells, slope]) + " |")
    factors_table = ["| method | factor | overrides of the base profile |", "|---|---:|---|"]
    for method, rows_of in result["table"].items():
        for factor, overrides in rows_of.items():
            shown = ", ".join(f"{k} {v}" for k, v in overrides.items()) or "(the profile itself)"
            factors_table.append(f"| {method} | {factor} | {shown} |")
    text = "\n\n".join(["\n".join(lines), _cost_table(result["points"]), "\n".join(factors_table)])
    if result["extrapolations"]:
        text += "\n\n" + "\n".join(f"* {e['text']}" for e in result["extrapolations"])
    return text + "\n"


def _cost_table(points: list[dict[str, Any]]) -> str:
    """What each factor cost where its network was trained: the cost model's multiples, the
    fit's CPU seconds (one thread) and the validation reconstruction's CPU-s per trajectory."""
    lines = [
        "| method | system | factor | model train x | model sample x | fit CPU-s | CPU-s / reconstruction |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    for p in sorted(points, key=lambda p: (p["method"], p["system"], p["factor"])):
        if p["split"] != VALIDATION or not p.get("fitted"):
            continue
        m = p["cost_multiples"]
        per = p.get("reconstruct_cpu_s_per_trajectory")
        lines.append(
            f"| {p['method']} | {p['system']} | {p['factor']} | {m['train']:.2f} | {m['sample']:.2f} | "
            f"{p['fit_cpu_s']:.0f} | {per:.2f} |"
        )
    return "\n".join(lines)


def figure(result: dict[str, Any], path: Path) -> None:
    """RMSE against the budget factor, log-log: one colour per method x system, validation
    dashed and test solid, each with its fitted trend dotted."""
    import matplotlib
    import matplotlib.ticker

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    series: dict[tuple[str, str, str], dict[int, float]] = {}
    for p in result["points"]:
        series.setdefault((p["method"], p["system"], p["split"]), {})[p["factor"]] = p["rmse"]
    colours = {}
    for (method, system, split), by_factor in sorted(series.items()):
        colour = colours.setdefault((method, system), f"C{len(colours)}")
        f = sorted(by_factor)
        style = "--" if split == VALIDATION else "-"
        ax.plot(
            f, [by_factor[x] for x in f], style, marker="o", color=colour, label=f"{method} {system} {split}"
        )
    for t in result["trends"]:
        grid = np.geomspace(min(t["factors"]), max(t["factors"]), 20)
        ax.plot(grid, t["a"] * grid ** t["b"], ":", color=colours[(t["method"], t["system"])], linewidth=1)
    ax.set_xscale("log", base=2)
    ax.set_yscale("log")
    ax.set_xticks(sorted({p["factor"] for p in result["points"]}))
    ax.xaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda v, _: f"{v:g}x"))
    ax.yaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda v, _: f"{v:g}"))
    ax.yaxis.set_minor_formatter(matplotlib.ticker.FuncFormatter(lambda v, _: f"{v:g}"))
    ax.set_xlabel(f"budget factor (x the {result['profile_base']} profile)")
    ax.set_ylabel("RMSE (mean over trials, paper's rule)")
    ax.set_title("Compute scaling: validation (dashed) and test (solid)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)  # the format from the suffix (write_report: SVG)
    plt.close(fig)


def write_report(points: list[dict[str, Any]], out: Path, profile: str = "cpu") -> dict[str, Any]:
    """Write ``summary.json``, ``scaling.md`` and ``scaling.svg`` into ``out``; returns the summary."""
    result = summary(points, profile)
    out = Path(out)
    _write_json(out / SUMMARY, result)
    (out / TABLE).write_text(markdown(result))
    if result["points"]:
        figure(result, out / FIGURE)
    return result
