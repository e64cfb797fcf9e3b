"""The trained state of a method that is one torch network: saving it to the model cache,
loading it back and counting its parameters, written once for every such method.

Kept apart from ``torch_utils`` so that importing a method module does not import torch
(the registry lists methods without it); torch is imported when a network is saved or
loaded, which only happens after a fit."""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar


class OneNetworkState:
    """Mixin for a ``Method`` whose whole trained state is the torch module in the attribute
    named by ``network_attribute``; supplies the interface's ``save``, ``load`` and
    ``parameter_count``. The method must set ``self.device``."""

    network_attribute: ClassVar[str] = "model"
    device: Any

    def _network(self) -> Any:
        return getattr(self, self.network_attribute)

    def save(self, directory: Path) -> None:
        from pidm_bench.methods.common.torch_utils import save_module

        save_module(self._network(), directory)

    def load(self, directory: Path) -> None:
        from pidm_bench.methods.common.torch_utils import load_module

        load_module(self._network(), directory).to(self.device)

    def parameter_count(self) -> int:
        from pidm_bench.methods.common.torch_utils import count_parameters

        return count_parameters(self._network())
