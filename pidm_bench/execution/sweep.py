"""``pidm-bench sweep``: a method on a grid of observation protocols (``GRIDS`` in
``pidm_bench.data.protocols``): observed fraction x noise, partial observation, irregular
times. Each protocol is one run of the method on the ID trials (by default the first
``GRID_TRIALS``, 10), resumable like ``run``, with the protocol in every record; a protocol
the method does not declare support for is skipped with a line, never failed."""

from __future__ import annotations

from typing import Any

from pidm_bench.core.errors import UnknownNameError
from pidm_bench.data.protocols import GRID_TRIALS, GRIDS, get_protocol
from pidm_bench.execution.api import MethodLike, run_spec
from pidm_bench.execution.runner import run_all
from pidm_bench.systems import SYSTEMS


def grid_protocols(grid: str) -> list[str]:
    """The protocols of ``grid`` ('sparsity-noise', 'partial', 'irregular' or 'all')."""
    if grid not in GRIDS:
        raise UnknownNameError("grid", grid, list(GRIDS))
    return list(GRIDS[grid])


def protocol_rows() -> list[dict[str, str]]:
    """Every named protocol of the grids, with the grid it belongs to and what it observes."""
    rows = [{"protocol": "obs10-noise05", "grid": "the paper's (frozen test files)"}]
    for grid in ("sparsity-noise", "partial", "irregular"):
        rows += [{"protocol": name, "grid": grid} for name in GRIDS[grid] if name != "obs10-noise05"]
    partial = "; ".join(
        f"{name}: {', '.join(system.state_names[c] for c in system.partial_channels)}"
        for name, system in SYSTEMS.items()
    )
    return [
        {
            **row,
            "observes": get_protocol(row["protocol"]).describe()
            + (f" ({partial})" if get_protocol(row["protocol"]).kind == "partial" else ""),
        }
        for row in rows
    ]


def sweep(
    method: MethodLike | list[MethodLike],
    grid: str = "all",
    trials: int = GRID_TRIALS,
    workers: int | None = None,
    **options: Any,
) -> dict[str, dict[str, Any]]:
    """Run ``method`` under every protocol of ``grid`` on the ID split, one method host per
    system for the whole grid (loaded and fitted once); returns the counts per protocol and
    system. A list of methods runs as one pool of (method, system) tasks and returns the
    counts by method, then protocol and system. ``options`` are ``pidm_bench.execution.api.run_spec``'s."""
    protocols = grid_protocols(grid)
    methods = method if isinstance(method, list) else [method]
    specs = [run_spec(m, trials=trials, **{**options, "splits": ["id"]}) for m in methods]
    by_method = {
        name: {p: {system: counts[p] for system, counts in by_system.items()} for p in protocols}
        for name, by_system in run_all(specs, workers=workers, protocols=protocols).items()
    }
    return by_method if isinstance(method, list) else by_method[specs[0].name]
