"""The verdict: each claim of the paper (abstract, results, conclusion), tested on our
records, one line each: holds, does not hold, or cannot tell from this suite, with the
effect size and its 95% CI and the table that shows it.

Effect sizes are ratios of mean RMSE over the same trials (``a / b`` < 1: ``a`` is the more
accurate), with a paired BCa bootstrap CI; differences are judged by that CI and the paired
Wilcoxon test (Holm-adjusted within a claim), never by a p-value alone. A published number
is matched only by an equivalence test (TOST at a stated margin) or a ratio CI, never by a
non-significant difference.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from pidm_bench.science.statistics import holm, paired_ratio, wilcoxon_paired
from pidm_bench.store.results import SCORE
from pidm_bench.systems import SYSTEM_NAMES

HOLDS, FAILS, UNKNOWN = "holds", "does not hold", "cannot tell"
MISSING_EFFECT = "—"
STIFF_HYPER = [
    ("rabinovich_fabrikant", "id"),
    ("rabinovich_fabrikant", "ood"),
    ("hyper5d", "id"),
    ("hyper5d", "ood"),
]
ALL_CONDITIONS = [(s, split) for s in SYSTEM_NAMES for split in ("id", "ood")]
LEARNED_BASELINES = ("csdi", "gru-ode", "esn")
# a chaotic condition for the Lyapunov claims: the truth's mean Rosenstein estimate above this
CHAOTIC_MLE = 0.05
# the margin of "preserves the exponent": within 25% of the truth's
MLE_MARGIN = 0.25


@dataclass
class Claim:
    """One line of the verdict."""

    claim: str
    source: str
    test: str
    effect: str
    verdict: str
    shown_in: str

    def row(self) -> list[str]:
        return [self.claim, self.source, self.test, self.effect, self.verdict, self.shown_in]


HEADERS = ["claim of the paper", "where", "what we test", "effect (95% CI)", "verdict", "shown in"]


@dataclass(frozen=True)
class Paired:
    """``a`` against ``b`` on one condition's common trials."""

    system: str
    split: str
    ratio: float
    low: float
    high: float
    p: float
    n: int

    @property
    def label(self) -> str:
        return f"{_short(self.system)} {self.split}"

    def text(self) -> str:
        return f"{self.label} {self.ratio:.2f} [{self.low:.2f}, {self.high:.2f}]"


def _short(system: str) -> str:
    return {"rabinovich_fabrikant": "RF", "lorenz63": "L63", "lorenz96": "L96", "hyper5d": "H5D"}.get(
        system, system.capitalize()
    )


def _scores(frame: pd.DataFrame, method: str, system: str, split: str, column: str = SCORE) -> pd.Series:
    hit = frame[(frame.method == method) & (frame.system == system) & (frame.split == split)]
    return hit.set_index("trial")[column].astype(float) if column in hit else pd.Series(dtype=float)


def paired(
    frame: pd.DataFrame, a: str, b: str, system: str, split: str, column: str = SCORE
) -> Paired | None:
    """mean(a) / mean(b) on the trials both have, its CI and the paired Wilcoxon p."""
    sa, sb = _scores(frame, a, system, split, column), _scores(frame, b, system, split, column)
    common = sa.index.intersection(sb.index)
    if len(common) < 2:
        return None
    x, y = sa.loc[common].to_numpy(), sb.loc[common].to_numpy()
    ratio, low, high = paired_ratio(x, y)
    return Paired(system, split, ratio, low, high, wilcoxon_paired(x, y), len(common))


def _compare(frame: pd.DataFrame, a: str, b: str, conditions: Sequence[tuple[str, str]]) -> list[Paired]:
    found = [paired(frame, a, b, s, split) for s, split in conditions]
    results = [p for p in found if p is not None]
    adjusted = holm([p.p for p in results])
    return [
        Paired(p.system, p.split, p.ratio, p.low, p.high, q, p.n)
        for p, q in zip(results, adjusted, strict=True)
    ]


def _better(p: Paired) -> bool:
    """``a`` significantly more accurate: the ratio CI below 1 and the (Holm) test below 0.05."""
    return p.high < 1 and p.p < 0.05


def _worse(p: Paired) -> bool:
    return p.low > 1 and p.p < 0.05


def _tally(results: list[Paired]) -> str:
    if not results:
        return "no paired records"
    better = sum(_better(p) for p in results)
    worse = sum(_worse(p) for p in results)
    return f"better on {better}, worse on {worse}, tied on {len(results) - better - worse} of {len(results)}"


def _effects(results: list[Paired], who: str = "", limit: int = 4) -> str:
    """The first ``limit`` effects and the tally of all, or a dash without paired records."""
    if not results:
        return MISSING_EFFECT
    shown = "; ".join(p.text() for p in results[:limit])
    return shown + ("; ..." if len(results) > limit else "") + f"; {who}{_tally(results)}"


def claim_beats_enkf_on_stiff_and_hyperchaotic(frame: pd.DataFrame) -> Claim:
    results = _compare(frame, "pidm-dp", "enkf", STIFF_HYPER)
    aug = _compare(frame, "pidm-dp", "enkf-aug", STIFF_HYPER)
    if len(results) < len(STIFF_HYPER):
        verdict = UNKNOWN
    else:
        verdict = HOLDS if all(_better(p) for p in results) else FAILS
    return Claim(
        "PIDM-DP decisively outperforms the EnKF on the stiff (Rabinovich-Fabrikant) and hyperchaotic "
        "(Hyper5D) systems",
        "abstract; Table grand summary; conclusion",
        "RMSE ratio pidm-dp / enkf (the text's oracle EnKF), paired over 30 trials, Holm over the 4 "
        f"conditions; against enkf-aug (the code's EnKF): {_tally(aug)}",
        _effects(results, "pidm-dp "),
        verdict,
        "tables/grand_summary",
    )


def claim_rf_ood_factor(frame: pd.DataFrame) -> Claim:
    p = paired(frame, "enkf", "pidm-dp", "rabinovich_fabrikant", "ood")
    if p is None:
        return Claim(
            "3.2x lower RMSE than the EnKF on Rabinovich-Fabrikant OOD", "abstract", "", "", UNKNOWN, ""
        )
    holds = p.low > 1 and p.p < 0.05 and p.low <= 3.2 <= p.high
    verdict = HOLDS if holds else FAILS
    return Claim(
        "On Rabinovich-Fabrikant OOD, PIDM-DP's RMSE is 3.2x lower than the EnKF's (0.1097 vs 0.3561)",
        "abstract; contributions; conclusion",
        "RMSE ratio enkf / pidm-dp on RF OOD: holds if the CI excludes 1 and contains 3.2",
        f"{p.ratio:.2f} [{p.low:.2f}, {p.high:.2f}], Wilcoxon p = {p.p:.2g}",
        verdict,
        "tables/grand_summary",
    )


def claim_over_unconstrained(frame: pd.DataFrame, baseline: str, published: float) -> Claim:
    results = [p for s, split in ALL_CONDITIONS if (p := paired(frame, baseline, "pidm-dp", s, split))]
    if not results:
        return Claim(f"up to {published}x over the unconstrained diffusion", "abstract", "", "", UNKNOWN, "")
    best = max(results, key=lambda p: p.ratio)
    better = sum(p.low > 1 and p.p < 0.05 for p in results)
    verdict = HOLDS if better == len(results) and best.low <= published <= best.high else FAILS
    return Claim(
        f"RMSE improvements of up to {published}x over an unconstrained diffusion baseline",
        "abstract; conclusion (up to 15x)",
        f"RMSE ratio {baseline} / pidm-dp on every condition ({baseline}: "
        + (
            "the unguided prior, what the paper's code ran)"
            if baseline == "ddpm-prior"
            else "data guidance only)"
        ),
        f"largest {best.text()}; pidm-dp better on {better} of {len(results)} conditions",
        verdict,
        "tables/grand_summary",
    )


def claim_physics_necessary(frame: pd.DataFrame) -> Claim:
    results = _compare(frame, "pidm-dp", "pure-ai", STIFF_HYPER)
    everywhere = _compare(frame, "pidm-dp", "pure-ai", ALL_CONDITIONS)
    if len(results) < len(STIFF_HYPER):
        verdict = UNKNOWN
    else:
        verdict = HOLDS if all(_better(p) for p in results) else FAILS
    return Claim(
        "The physics constraint is necessary for reliable reconstruction of stiff and hyperchaotic "
        "trajectories",
        "conclusion",
        "RMSE ratio pidm-dp / pure-ai (the same network and data guidance, without the DP-RK45 term) on RF "
        f"and Hyper5D; on all 10 conditions pidm-dp is {_tally(everywhere)}",
        _effects(results),
        verdict,
        "tables/grand_summary",
    )


def claim_any_positive_weight(ablation: pd.DataFrame, method: str = "pidm-dp") -> Claim:
    from pidm_bench.render.ablation import ablation_label

    zero = ablation_label(method, 0.0)
    rows = []
    for system in SYSTEM_NAMES:
        for lam in (0.5, 1.0, 2.0, 5.0):
            p = (
                paired(ablation, ablation_label(method, lam), zero, system, "id")
                if not ablation.empty
                else None
            )
            if p is not None:
                rows.append((system, lam, p))
    if not rows:
        return Claim("any positive physics weight helps", "ablation", "", "", UNKNOWN, "tables/ablation")
    helped = [(s, lam, p) for s, lam, p in rows if p.ratio < 1]
    hurt = [(s, lam, p) for s, lam, p in rows if p.ratio >= 1]
    clearly = sum(p.high < 1 for _, _, p in rows)
    if not hurt and clearly == len(rows):
        verdict = HOLDS
    elif hurt:
        verdict = FAILS
    else:
        verdict = UNKNOWN
    worst = max(rows, key=lambda r: r[2].ratio)
    return Claim(
        "Any positive physics weight gives an immediate, substantial improvement over lambda = 0",
        "Table ablation; section ablation",
        "RMSE ratio lambda > 0 / lambda = 0 (ours keeps the data guidance at 0), N = 5 ID trials per system",
        f"lower at {len(helped)} of {len(rows)} (system, lambda) points, CI below 1 at {clearly}; worst "
        f"{_short(worst[0])} lambda = {worst[1]:g}: {worst[2].ratio:.2f} [{worst[2].low:.2f}, "
        f"{worst[2].high:.2f}]",
        verdict,
        "tables/ablation",
    )


def claim_system_identification(frame: pd.DataFrame) -> Claim:
    from pidm_bench.science.statistics import summarise

    g = frame[(frame.method == "pidm-dp") & (frame.system == "lorenz63") & (frame.split == "id")]
    if g.empty or "m.mape.rho" not in g:
        return Claim("implicit system identification: rho at 5.3% MAPE", "abstract", "", "", UNKNOWN, "")
    s = summarise(g["m.mape.rho"].to_numpy(dtype=float))
    floor = float(np.nanmean(g["m.mape_midpoint.rho"].to_numpy(dtype=float)))
    aug = frame[(frame.method == "enkf-aug") & (frame.system == "lorenz63") & (frame.split == "id")]
    aug_mape = float(np.nanmean(aug["m.mape.rho"])) if "m.mape.rho" in aug and len(aug) else float("nan")
    informative = s.ci_high < floor
    verdict = HOLDS if informative and s.ci_low <= 5.3 <= s.ci_high else FAILS
    return Claim(
        "The joint state-parameter representation recovers the Rayleigh number with 5.3% MAPE from 10% "
        "observations",
        "abstract; Table sysid",
        "pidm-dp's rho MAPE on Lorenz-63 ID with its bootstrap CI, against the midpoint floor "
        f"({floor:.1f}%) and "
        f"enkf-aug ({aug_mape:.1f}%); holds if below the floor and the CI contains 5.3",
        f"{s.mean:.1f}% [{s.ci_low:.1f}, {s.ci_high:.1f}]",
        verdict,
        "tables/sysid",
    )


def _mle_ratio(
    frame: pd.DataFrame, method: str, system: str, split: str
) -> tuple[float, float, float] | None:
    g = frame[(frame.method == method) & (frame.system == system) & (frame.split == split)]
    if len(g) < 2 or "m.mle_reconstruction" not in g:
        return None
    rec, truth = g["m.mle_reconstruction"].to_numpy(dtype=float), g["m.mle_truth"].to_numpy(dtype=float)
    if np.nanmean(truth) < CHAOTIC_MLE:
        return None
    return paired_ratio(rec, truth)


def claim_lyapunov(frame: pd.DataFrame, method: str, preserved: bool) -> Claim:
    results = [(s, split, r) for s, split in ALL_CONDITIONS if (r := _mle_ratio(frame, method, s, split))]
    if not results:
        return Claim(f"{method} Lyapunov", "", "", "", UNKNOWN, "tables/lyapunov_id")
    text = "; ".join(
        f"{_short(s)} {split} {r[0]:.2f} [{r[1]:.2f}, {r[2]:.2f}]" for s, split, r in results[:4]
    )
    within = sum(r[1] >= 1 - MLE_MARGIN and r[2] <= 1 + MLE_MARGIN for _, _, r in results)
    below = sum(r[2] < 1 for _, _, r in results)
    if preserved:
        verdict = HOLDS if within == len(results) else (FAILS if below else UNKNOWN)
        return Claim(
            "Topological validation: PIDM-DP preserves the chaotic invariant measure (its maximal Lyapunov "
            "exponent matches the truth's)",
            "abstract; section Lyapunov",
            "ratio of the Rosenstein MLE of the reconstruction to the truth's, paired, on the "
            f"{len(results)} "
            f"conditions whose truth is chaotic (MLE > {CHAOTIC_MLE}); equivalent if the CI lies within "
            f"1 +- {MLE_MARGIN}",
            f"{text}; within the margin on {within}, below the truth on {below}",
            verdict,
            "tables/lyapunov_id",
        )
    collapsed = sum(r[2] < 0.5 for _, _, r in results)
    verdict = HOLDS if collapsed == len(results) else (FAILS if collapsed == 0 else UNKNOWN)
    return Claim(
        "The unconstrained model suffers Lyapunov collapse (near-zero exponents: smooth periodic orbits)",
        "conclusion; section Lyapunov",
        f"the same ratio for {method}: collapse if the CI lies below 0.5",
        f"{text}; collapsed on {collapsed} of {len(results)}",
        verdict,
        "tables/lyapunov_id",
    )


def claim_beats_learned_baselines(frame: pd.DataFrame) -> Claim:
    lines, wins, tested = [], 0, 0
    for system, split in ALL_CONDITIONS:
        means = {
            m: float(_scores(frame, m, system, split).mean())
            for m in LEARNED_BASELINES
            if len(_scores(frame, m, system, split))
        }
        if not means or not len(_scores(frame, "pidm-dp", system, split)):
            continue
        strongest = min(means, key=means.get)
        p = paired(frame, "pidm-dp", strongest, system, split)
        if p is None:
            continue
        tested += 1
        wins += _better(p)
        lines.append(f"{p.label} vs {strongest} {p.ratio:.2f} [{p.low:.2f}, {p.high:.2f}]")
    verdict = UNKNOWN if tested < len(ALL_CONDITIONS) else HOLDS if wins == tested else FAILS
    return Claim(
        "PIDM-DP achieves the lowest mean RMSE against CSDI, GRU-ODE and ESN on all 10 benchmarks",
        "abstract; contributions; Table SOA",
        "RMSE ratio pidm-dp / the best of csdi, gru-ode, esn on each condition (all tuned with the same "
        "procedure and budget, docs/tuning.md); holds if significantly lower on all 10",
        f"significantly lower on {wins} of {tested}: "
        + "; ".join(lines[:3])
        + ("; ..." if len(lines) > 3 else ""),
        verdict,
        "tables/soa",
    )


def claim_against_strongest_non_oracle(frame: pd.DataFrame) -> Claim:
    candidates = [m for m in ("enks-aug", "enkf-aug") if (frame.method == m).any()]
    if not candidates:
        return Claim("against the strongest non-oracle baseline", "", "", "", UNKNOWN, "")
    strongest = min(candidates, key=lambda m: float(frame[frame.method == m][SCORE].mean()))
    results = _compare(frame, "pidm-dp", strongest, ALL_CONDITIONS)
    verdict = HOLDS if results and all(_better(p) for p in results) else (UNKNOWN if not results else FAILS)
    return Claim(
        "Physics-informed generative sampling is a principled alternative to classical ensemble data "
        "assimilation (which fails on stiff systems)",
        "conclusion",
        f"RMSE ratio pidm-dp / {strongest} (the strongest baseline that is not handed the parameters: "
        "the augmented ensemble smoother) on all 10 conditions",
        _effects(results, "pidm-dp "),
        verdict,
        "leaderboard",
    )


def claim_smooth_systems_favour_enkf(frame: pd.DataFrame) -> Claim:
    smooth = [(s, split) for s in ("lorenz63", "rossler", "lorenz96") for split in ("id", "ood")]
    results = _compare(frame, "enkf", "pidm-dp", smooth)
    verdict = (
        UNKNOWN if len(results) < len(smooth) else (HOLDS if all(_better(p) for p in results) else FAILS)
    )
    return Claim(
        "On the smooth, well-conditioned systems (Lorenz, Rossler) and on Lorenz-96 the EnKF oracle holds an "
        "advantage over PIDM-DP",
        "Table grand summary caption; results, smooth and high-dimensional systems",
        "RMSE ratio enkf / pidm-dp on Lorenz-63, Rossler and Lorenz-96",
        _effects(results, "enkf "),
        verdict,
        "tables/grand_summary",
    )


def _no_card(claim: str, source: str, system: str) -> Claim:
    """The line of a claim about a system's dynamics when its card has not been rendered."""
    return Claim(
        claim,
        source,
        "the dynamics card (pidm-bench dynamics) has not been rendered",
        MISSING_EFFECT,
        UNKNOWN,
        f"dynamics/{system}",
    )


def claim_hyperchaotic(cards: dict[str, dict]) -> Claim:
    card = cards.get("hyper5d")
    if not card:
        return _no_card(
            "Hyper5D is hyperchaotic (two positive Lyapunov exponents)", "section systems", "hyper5d"
        )
    canonical = card.get("canonical", {})
    positive = canonical.get("n_positive")
    counts = {split: card.get("splits", {}).get(split, {}).get("label_counts", {}) for split in ("id", "ood")}
    hyper_trials = sum(c.get("hyperchaotic", 0) for c in counts.values())
    spectrum = ", ".join(f"{v:.3f}" for v in (canonical.get("exponents") or [])[:3] if v is not None)
    labels = "; ".join(
        f"{split}: " + ", ".join(f"{k} {v}" for k, v in c.items() if v) for split, c in counts.items()
    )
    verdict = HOLDS if positive is not None and positive >= 2 and hyper_trials > 0 else FAILS
    return Claim(
        "The 5-D system is hyperchaotic: two positive Lyapunov exponents (the premise of the claims about "
        "hyperchaotic systems)",
        "sections systems, results, conclusion",
        "the full Lyapunov spectrum by the QR (Benettin) method at the canonical parameters and on each "
        "of the 60 test trajectories (dynamics card)",
        f"canonical: {positive} positive exponents (largest {spectrum}); test trajectories {labels}",
        verdict,
        "dynamics/hyper5d",
    )


def claim_stiff(cards: dict[str, dict]) -> Claim:
    card = cards.get("rabinovich_fabrikant")
    if not card:
        return _no_card(
            "Rabinovich-Fabrikant is stiff, with Jacobian eigenvalues of order 10^3",
            "abstract; section systems",
            "rabinovich_fabrikant",
        )
    radii = [
        t["stiffness"]["radius_max"]
        for split in ("id", "ood")
        for t in card.get("splits", {}).get(split, {}).get("trials", [])
        if t.get("stiffness")
    ]
    ratios = [
        t["stiffness"]["ratio_median"]
        for split in ("id", "ood")
        for t in card.get("splits", {}).get(split, {}).get("trials", [])
        if t.get("stiffness")
    ]
    if not radii:
        return Claim(
            "Rabinovich-Fabrikant is stiff",
            "abstract",
            "no stiffness in the card",
            MISSING_EFFECT,
            UNKNOWN,
            "",
        )
    largest = max(radii)
    return Claim(
        "Rabinovich-Fabrikant is a stiff system with Jacobian eigenvalues of order 10^3 (the premise of the "
        "linear guidance schedule and of the claims about stiff systems)",
        "abstract; sections systems and guidance",
        "the Jacobian's eigenvalues along the 60 test trajectories (dynamics card): the largest modulus, "
        "and the median stiffness ratio max|Re mu| / min|Re mu|",
        f"largest eigenvalue modulus {largest:.1f} over all test windows; median stiffness ratio "
        f"{np.median(ratios):.1f} (median over trials)",
        HOLDS if largest >= 100 else FAILS,
        "dynamics/rabinovich_fabrikant",
    )


def claim_speed(frame: pd.DataFrame) -> Claim:
    t = "t.reconstruct_seconds"
    if t not in frame:
        return Claim("speed", "", "", "", UNKNOWN, "tables/timing")
    pidm = frame[frame.method == "pidm-dp"][t].astype(float)
    enkf = frame[frame.method == "enkf"][t].astype(float)
    if pidm.empty or enkf.empty:
        return Claim("speed", "", "", "", UNKNOWN, "tables/timing")
    ratio = float(pidm.mean() / enkf.mean())
    return Claim(
        "A strided (DDIM-type) sampler of about 50 steps would bring PIDM-DP to about 2-3 s per trajectory, "
        "approaching EnKF speeds",
        "section computational cost",
        "seconds per trajectory of our strided pidm-dp (the cpu profile's steps) and of the EnKF on the same "
        "CPU; the paper's own timings are GPU (P100) figures we cannot rerun",
        f"pidm-dp {pidm.mean():.2f} s, enkf {enkf.mean():.3f} s per trajectory: {ratio:.0f}x the EnKF's time",
        HOLDS if pidm.mean() <= 3 and ratio <= 10 else (FAILS if ratio > 10 else UNKNOWN),
        "tables/timing",
    )


def verdict_rows(frame: pd.DataFrame, ablation: pd.DataFrame, cards: dict[str, dict]) -> list[list[str]]:
    """The verdict table's rows, from the latest per-trial records (``frame``), the ablation's
    and the dynamics cards."""
    claims = [
        claim_beats_enkf_on_stiff_and_hyperchaotic(frame),
        claim_rf_ood_factor(frame),
        claim_smooth_systems_favour_enkf(frame),
        claim_over_unconstrained(frame, "ddpm-prior", 15.4),
        claim_physics_necessary(frame),
        claim_any_positive_weight(ablation),
        claim_system_identification(frame),
        claim_lyapunov(frame, "pidm-dp", preserved=True),
        claim_lyapunov(frame, "ddpm-prior", preserved=False),
        claim_beats_learned_baselines(frame),
        claim_against_strongest_non_oracle(frame),
        claim_hyperchaotic(cards),
        claim_stiff(cards),
        claim_speed(frame),
    ]
    return [c.row() for c in claims]
