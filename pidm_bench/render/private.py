"""The private test set's summary: for each method and condition, the mean RMSE on the public
test trials and on a private test set (``pidm_bench.data.private``), and the ratio
private/public with its bootstrap CI, as a small Markdown table. The two sets are different
trials, so the ratio is of means, each set resampled on its own; a method tuned to the public
test trials shows a ratio above 1 there."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
from tabulate import tabulate

from pidm_bench.core.errors import BenchError
from pidm_bench.data.private import private_fingerprint, private_results_dir
from pidm_bench.render.formats import fmt
from pidm_bench.science.statistics import ratio_of_means
from pidm_bench.store.results import SCORE, latest, load_records, records_frame

CONDITION = ["method", "system", "split"]


def private_summary(
    results_dir: Path, *, datasets: Path, profile: str, methods: list[str] | None = None
) -> pd.DataFrame:
    """One row per method and condition with records on both sets: n and mean RMSE (the
    leaderboard's score, a failed trial counting 999) of each, and the ratio private/public
    with its 95% CI. ``datasets`` is the private set's folder, whose records lie under
    ``results_dir/private-<fingerprint>``; the public ones are read as every table reads them."""
    fp = private_fingerprint(datasets)
    if fp is None:
        raise BenchError(
            f"--datasets {datasets} is not a private test set; build one with "
            "'pidm-bench datasets private --key KEYFILE --out DIR'"
        )
    private_dir = private_results_dir(results_dir, datasets)
    private = latest(records_frame(load_records(private_dir, profile, datasets=datasets)))
    public = latest(records_frame(load_records(results_dir, profile)))
    if private.empty:
        raise BenchError(
            f"no {profile} records of the private set under {private_dir}; make them with "
            f"'pidm-bench run --datasets {datasets} --profile {profile} --method NAME'"
        )
    if methods is not None:
        private = private[private["method"].isin(methods)]
    by_condition = {key: frame for key, frame in public.groupby(CONDITION)} if not public.empty else {}
    rows = []
    for (method, system, split), mine in private.groupby(CONDITION, sort=True):
        theirs = by_condition.get((method, system, split))
        if theirs is None:
            continue
        ratio, low, high = ratio_of_means(mine[SCORE].to_numpy(), theirs[SCORE].to_numpy())
        rows.append(
            {
                "method": method,
                "system": system,
                "split": split,
                "n_public": len(theirs),
                "rmse_public": float(theirs[SCORE].mean()),
                "n_private": len(mine),
                "rmse_private": float(mine[SCORE].mean()),
                "ratio": ratio,
                "ci_low": low,
                "ci_high": high,
            }
        )
    columns = [
        *CONDITION,
        "n_public",
        "rmse_public",
        "n_private",
        "rmse_private",
        "ratio",
        "ci_low",
        "ci_high",
    ]
    return pd.DataFrame(rows, columns=columns)


def summary_markdown(summary: pd.DataFrame, *, fingerprint: str) -> str:
    """``private_summary`` as a Markdown table under a line naming the key's fingerprint."""
    rows = [
        {
            "method": r.method,
            "system": r.system,
            "split": r.split,
            "public RMSE (n)": f"{fmt(r.rmse_public)} ({r.n_public})",
            "private RMSE (n)": f"{fmt(r.rmse_private)} ({r.n_private})",
            "private / public [95% CI]": f"{fmt(r.ratio, 3)} [{fmt(r.ci_low, 3)}, {fmt(r.ci_high, 3)}]",
        }
        for r in summary.itertuples()
    ]
    head = (
        f"Private test set (key fingerprint {fingerprint}) against the public test trials: mean RMSE "
        "and the ratio of means, its CI a bootstrap of each set's trials on their own."
    )
    per_method = [
        {
            "method": method,
            "conditions": len(g),
            "median ratio": fmt(float(g["ratio"].median()), 3),
            "private worse (CI above 1)": int((g["ci_low"] > 1).sum()),
            "private better (CI below 1)": int((g["ci_high"] < 1).sum()),
            "no detectable difference": int(((g["ci_low"] <= 1) & (g["ci_high"] >= 1)).sum()),
        }
        for method, g in summary.groupby("method", sort=True)
    ]
    by_method = (
        "Per method: on how many conditions the private set's mean RMSE is detectably above the "
        "public one (a method fitted to the public test trials would be), below it, or neither.\n\n"
        + tabulate(per_method, headers="keys", tablefmt="github")
    )
    return head + "\n\n" + by_method + "\n\n" + tabulate(rows, headers="keys", tablefmt="github") + "\n"
