"""How often a guided sampler ran unguided: per method and system, the reverse steps per trial
whose guidance was skipped as non-finite, those the physics cutoff zeroed, and the
fallbacks, read from the records' numeric diagnostics (``d.guidance_*`` columns). A method
that records no such counts has no rows."""

from __future__ import annotations

import numpy as np
import pandas as pd

from pidm_bench.render.formats import MISSING, fmt

SKIPPED, CUTOFF, FALLBACKS = "d.guidance_skipped_nonfinite", "d.guidance_phy_cutoff", "d.guidance_fallbacks"
HEADERS = [
    "method",
    "system",
    "trials",
    "non-finite guidance steps per trial",
    "trials with any",
    "physics-cutoff steps per trial",
    "fallbacks",
]
NOTE = (
    "A non-finite loss or gradient skips that trial's guidance for that reverse step (the step is the plain "
    "denoising step); the cutoff zeroes the physics gradient where the physics MSE exceeds 1e4; a fallback "
    "is an exception in the guidance (the whole batch steps unguided). Counts per trial over all its "
    "conditions, ID and OOD."
)


def _mean(values: np.ndarray, digits: int) -> str:
    return fmt(float(np.nanmean(values)), digits) if len(values) and np.isfinite(values).any() else MISSING


def guidance_rows(frame: pd.DataFrame) -> list[list[str]]:
    """One row per method and system that recorded guidance counts."""
    if frame.empty or SKIPPED not in frame:
        return []
    rows = []
    for (method, system), g in frame.dropna(subset=[SKIPPED]).groupby(["method", "system"]):
        skipped = g[SKIPPED].to_numpy(dtype=float)
        cutoff = g[CUTOFF].to_numpy(dtype=float) if CUTOFF in g else np.array([])
        fallbacks = g[FALLBACKS].to_numpy(dtype=float) if FALLBACKS in g else np.array([])
        rows.append(
            [
                str(method),
                str(system),
                str(len(g)),
                _mean(skipped, 1),
                f"{int((skipped > 0).sum())} of {len(g)}",
                _mean(cutoff, 1),
                fmt(float(np.nansum(fallbacks)), 0) if len(fallbacks) else MISSING,
            ]
        )
    return rows
