"""Regimes-table rows from written dynamics cards: the spectra a card computed for its test
trials (by :func:`pidm_bench.science.dynamics.lyapunov_spectrum` under the system's
settings, from each trial's first kept state, as the table's own computation does), with the
time-averaged divergence integrated beside them, so that a card's labels become the frozen
table's without integrating the tangent dynamics again (``pidm-bench datasets regimes
--from-cards DIR``)."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import numpy as np

from pidm_bench.core.errors import DatasetError
from pidm_bench.data.api import load_test_set
from pidm_bench.data.regimes import RegimeRow
from pidm_bench.science.dynamics import SETTINGS, orbit_divergence
from pidm_bench.store.dynamics_card import card_path, load_card
from pidm_bench.systems import get_system


def _float(value: float | None) -> float:
    return float("nan") if value is None else float(value)


def rows_from_card(out_dir: Path, system: str) -> list[RegimeRow]:
    """The table rows of ``system``'s test trials from its card under ``out_dir``; the card
    must have been written on the frozen test files under the system's current settings."""
    card = load_card(card_path(out_dir, system))
    settings = SETTINGS[system]
    written = {k: v for k, v in card.settings.model_dump().items() if k != "zero_tolerance"}
    if written != asdict(settings):
        raise DatasetError(f"the {system} card was written under other spectrum settings ({written})")
    spec = get_system(system)
    rows = []
    for split, entry in card.splits.items():
        ts = load_test_set(system, split)
        if entry.sha256 != ts.sha256:
            raise DatasetError(f"the {system} card's {split} trials are not the frozen test file's")
        divergence = orbit_divergence(
            spec.vector_field, ts.states[:, 0].astype(float), ts.params, settings, spec.amplitude_bound
        )
        for t in entry.trials:
            bounded = t.label != "unbounded"
            rows.append(
                RegimeRow(
                    system=system,
                    split=split,
                    trial=t.trial,
                    label=t.label,
                    n_positive=t.n_positive,
                    kaplan_yorke=_float(t.kaplan_yorke),
                    exponent_sum=float(np.sum([_float(v) for v in t.exponents])),
                    divergence=float(divergence[t.trial]) if bounded else float("nan"),
                    window_mle=_float(t.window_mle),
                    escape_time=_float(t.escape_time),
                    exponents=tuple(_float(v) for v in t.exponents),
                    stderr=tuple(_float(v) for v in t.stderr),
                )
            )
    return rows
