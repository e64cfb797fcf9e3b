"""Which methods the conditions cannot tell apart: the Friedman test over the conditions, then
the Nemenyi post-hoc test on the methods' mean ranks (Demšar 2006, the critical-difference
diagram).

Why these tests: a method's mean rank over the conditions is the leaderboard's one number,
and the conditions (systems and splits) are the independent blocks; the Friedman test asks
whether the ranks differ at all without assuming the RMSEs of different systems share a
scale, and the Nemenyi test compares every pair of mean ranks at once, with one critical
difference (CD) that holds the family-wise error at ALPHA. Two methods whose mean ranks lie
within the CD are statistically tied. With 10 conditions the test is coarse: ties say "not
told apart here", not "equal".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import stats as sps

from pidm_bench.science.statistics import ALPHA


@dataclass(frozen=True)
class RankTest:
    """The mean rank of each method (best first) over ``conditions`` blocks, the Friedman
    p-value, the Nemenyi critical difference at ``alpha`` and the tied groups (maximal runs
    of methods, in rank order, whose mean ranks all lie within the CD; none of them inside
    another)."""

    mean_ranks: dict[str, float]
    conditions: int
    friedman_p: float
    cd: float
    groups: list[list[str]]
    alpha: float = ALPHA

    def tied_with(self, method: str) -> list[str]:
        """The methods ``method`` is statistically tied with (itself left out)."""
        tied = {m for g in self.groups if method in g for m in g} - {method}
        return sorted(tied, key=lambda m: self.mean_ranks[m])


def nemenyi_cd(k: int, n: int, alpha: float = ALPHA) -> float:
    """The Nemenyi critical difference of mean ranks for ``k`` methods over ``n`` blocks:
    q_alpha * sqrt(k (k + 1) / (6 n)), q_alpha the studentized range quantile over sqrt 2."""
    q = sps.studentized_range.ppf(1 - alpha, k, np.inf) / math.sqrt(2)
    return float(q * math.sqrt(k * (k + 1) / (6 * n)))


def rank_test(stats: pd.DataFrame, alpha: float = ALPHA) -> RankTest | None:
    """The test on the per-condition ranks of ``stats`` (columns method, system, split,
    rank), over the methods that ran every condition; None where fewer than three methods
    or two conditions leave nothing to test."""
    table = stats.pivot_table(index=["system", "split"], columns="method", values="rank").dropna(axis=1)
    k, n = table.shape[1], table.shape[0]
    if k < 3 or n < 2:
        return None
    # the Friedman statistic ranks each block itself: the leaderboard's ranks are those ranks
    p = float(sps.friedmanchisquare(*[table[m].to_numpy(dtype=float) for m in table]).pvalue)
    ranks = table.rank(axis=1).mean().sort_values(kind="stable")
    cd = nemenyi_cd(k, n, alpha)
    order, values = list(ranks.index), ranks.to_numpy(dtype=float)
    groups: list[list[str]] = []
    for i in range(k):
        j = int(np.searchsorted(values, values[i] + cd, side="right"))  # every method within the CD
        run = order[i:j]
        if len(run) > 1 and not any(set(run) <= set(g) for g in groups):
            groups.append(run)
    if not np.isfinite(p) or p >= alpha:  # the ranks do not differ at all: one tie
        groups = [order]
    return RankTest({m: float(r) for m, r in ranks.items()}, n, p, cd, groups, alpha)
