"""Shared test settings: results and model caches in temporary folders, so tests never
touch a user's results; the trajectory cache is shared (it is content-checked)."""

from __future__ import annotations

import pytest


@pytest.fixture
def results_dir(tmp_path):
    return tmp_path / "results"


@pytest.fixture(autouse=True)
def _quiet_torch_threads():
    """Tests run on 2 cores next to other work: one intra-op thread is faster and steadier."""
    try:
        import torch
    except ImportError:
        yield
        return
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
