"""The short Markdown dynamics card (``<out>/dynamics/<system>.md``) of a
:class:`~pidm_bench.store.dynamics_card.DynamicsCard`: the canonical spectrum beside the
literature, the check that the exponents sum to the time-averaged divergence, the step's
accuracy beside the data solver's, the regime counts per test split beside the data's
tail-heuristic labels, and the trials where the two differ."""

from __future__ import annotations

from collections import Counter

import numpy as np

from pidm_bench.data.generate import DT, KEPT_STEPS, TRANSIENT_STEPS
from pidm_bench.science.dynamics import REGIMES, heuristic_class
from pidm_bench.store.dynamics_card import DynamicsCard, SplitEntry, TrialEntry

# the span the data solver integrates a trajectory over (transient and kept window)
DATA_SPAN = (TRANSIENT_STEPS + KEPT_STEPS) * DT


def _fmt(value: float | None, digits: int = 4) -> str:
    return "n/a" if value is None else f"{value:.{digits}f}"


def _disagreements(split: str, entry: SplitEntry) -> list[str]:
    """One Markdown line per (heuristic label, spectrum label) pair that differ in a split:
    the trials, the range of their lambda_1 and of their window MLE (a positive window MLE
    with a settling spectrum is a chaotic transient in the test window)."""
    groups: dict[tuple[str, str], list[TrialEntry]] = {}
    for t in entry.trials:
        if t.heuristic_label != heuristic_class(t.label):
            groups.setdefault((t.heuristic_label, t.label), []).append(t)
    lines = []
    for (old, new), trials in groups.items():
        ids = ", ".join(str(t.trial) for t in trials)
        window = [t.window_mle for t in trials if t.window_mle is not None]
        lam = [t.exponents[0] for t in trials if t.exponents[0] is not None]
        escapes = [t.escape_time for t in trials if t.escape_time is not None]
        detail = [f"lambda_1 {min(lam):.4f} to {max(lam):.4f}"] if lam else []
        detail += [f"window MLE {min(window):.3f} to {max(window):.3f}"] if window else []
        detail += [f"left the bound at t = {min(escapes):.0f} to {max(escapes):.0f}"] if escapes else []
        lines.append(f"- {split}, tail heuristic {old}, spectrum {new}: trials {ids} ({'; '.join(detail)})")
    return lines


def render_card(card: DynamicsCard) -> str:
    """A short Markdown card: the canonical spectrum beside the literature, the divergence
    check, the step's accuracy, the label counts per split beside the data's tail-heuristic
    labels, and the trials where they differ."""
    s, c, ref = card.settings, card.canonical, card.literature
    published = list(ref.exponents) if ref is not None else []
    lines = [
        f"# Dynamics card: {card.title}",
        "",
        f"{card.method}; DP5 step {s.h}, QR every {s.qr_every} steps, {s.transient:g} "
        f"time units of transient, then {s.duration:g} averaged (standard errors from "
        f"{s.blocks} blocks); exponents with |lambda| <= {s.zero_tolerance:.3g} count as zero.",
        "",
        "## Canonical parameters",
        "",
        ", ".join(f"{k} = {v:.4g}" for k, v in c.params.items())
        + f": mean over {c.starts} starts (standard error across starts); start labels: "
        + ", ".join(f"{k} {v}" for k, v in sorted(Counter(c.start_labels).items()))
        + ".",
        "",
        "| i | ours | s.e. | literature |",
        "|---|---|---|---|",
    ]
    for i, (lam, se) in enumerate(zip(c.exponents, c.stderr, strict=True)):
        lit = published[i] if i < len(published) and published[i] is not None else None
        lines.append(f"| {i + 1} | {_fmt(lam)} | {_fmt(se)} | {_fmt(lit, 3) if lit is not None else ''} |")
    stiff = c.stiffness
    lines += [
        "",
        f"Label **{c.label}** ({c.n_positive} positive); Kaplan-Yorke dimension "
        f"{_fmt(c.kaplan_yorke, 3)}"
        + (f" (literature {ref.kaplan_yorke})" if ref is not None and ref.kaplan_yorke else "")
        + ".",
        f"Literature: {ref.source}." if ref is not None else "Literature: no published value.",
    ]
    if ref is not None and ref.n_positive is not None:
        lines.append(f"Positive exponents: {c.n_positive} here, {ref.n_positive} in the literature.")
    if ref is not None and ref.note:
        lines.append(f"Note: {ref.note}.")
    lines += _divergence_lines(card) + _accuracy_lines(card)
    if stiff is not None:
        lines.append(
            f"Stiffness ratio median {stiff.ratio_median:.3g} (max {stiff.ratio_max:.3g}); "
            f"Jacobian spectral radius median {stiff.radius_median:.3g}, max {stiff.radius_max:.3g}."
        )
    lines += [
        "",
        "## Test trajectories",
        "",
        "| split | " + " | ".join(REGIMES) + " | tail-heuristic labels | agreement |",
        "|---|" + "---|" * (len(REGIMES) + 2),
    ]
    for split, entry in card.splits.items():
        counts = " | ".join(str(entry.label_counts[r]) for r in REGIMES)
        old = ", ".join(f"{k} {v}" for k, v in sorted(entry.heuristic_counts.items()))
        lines.append(f"| {split} | {counts} | {old} | {entry.agreement:.0%} |")
    lines += ["", "Where the spectrum and the tail-heuristic label (the data's `regime` column) differ:", ""]
    differ = [line for split, entry in card.splits.items() for line in _disagreements(split, entry)]
    lines += differ or ["- nowhere"]
    stiff_ratio = [t.stiffness.ratio_median for e in card.splits.values() for t in e.trials]
    radius = [t.stiffness.radius_max for e in card.splits.values() for t in e.trials]
    lines += [
        "",
        f"Along the test windows: median stiffness ratio {np.median(stiff_ratio):.3g} (median over "
        f"trials), largest Jacobian spectral radius {max(radius):.3g}.",
        "",
        *_unbounded_lines(card),
        f"Computed in {card.elapsed_s:.0f} s from the test files "
        + ", ".join(f"{k} sha256 {v.sha256[:12]}" for k, v in card.splits.items())
        + "."
        + (
            f" Trial spectra from the regimes table sha256 {card.regimes_sha256[:12]}."
            if card.regimes_sha256
            else ""
        ),
        "",
    ]
    return "\n".join(lines)


def _divergence_lines(card: DynamicsCard) -> list[str]:
    """The check that the exponents sum to the time-averaged divergence of the vector field
    (Liouville): at the canonical parameters, and the largest gap over the bounded trials."""
    c = card.canonical
    if c.divergence is None:
        return []
    total = sum(v for v in c.exponents if v is not None)
    lines = [
        f"Divergence check: the exponents sum to {total:.4f}; the time-averaged divergence of the "
        f"vector field along the orbits is {c.divergence:.4f} (difference {total - c.divergence:.2g})."
    ]
    if card.notes and "divergence" in card.notes:
        lines.append(f"({card.notes['divergence'].capitalize()}.)")
    gaps = [
        abs(sum(t.exponents) - t.divergence)
        for e in card.splits.values()
        for t in e.trials
        if t.divergence is not None and None not in t.exponents
    ]
    if gaps:
        lines.append(f"Over the {len(gaps)} bounded test trials the largest gap is {max(gaps):.2g}.")
    return lines


def _accuracy_lines(card: DynamicsCard) -> list[str]:
    a = card.accuracy
    if a is None:
        return []
    return [
        f"Accuracy: one DP5 step of {card.settings.h} has a relative local error of "
        f"{a.step_error_median:.1g} "
        f"(median; max {a.step_error_max:.1g}) on the canonical orbits; the data solver, {a.data_solver}, "
        f"holds its local error to rtol {a.data_rtol:g}, atol {a.data_atol:g}."
    ]


def _unbounded_lines(card: DynamicsCard) -> list[str]:
    """What an ``unbounded`` label means, where a trial has one: the solver and horizon it
    depends on."""
    if not any(e.label_counts["unbounded"] for e in card.splits.values()):
        return []
    s = card.settings
    return [
        f"'unbounded' is relative to the integration: the orbit left the amplitude bound within "
        f"{s.transient + s.duration:g} time units of fixed-step DP5 (h = {s.h}), while the data "
        f"solver kept every test trajectory inside the bound over its {DATA_SPAN:g} time units (a "
        f"draw that left it was redrawn). A later escape and a step-dependent one read the same: "
        f"another step or solver can keep such an orbit bounded, or lose it.",
        "",
    ]
