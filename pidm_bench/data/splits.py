"""The benchmark's splits and their seeds (paper: train 42, test ID 43, test OOD 44)."""

from __future__ import annotations

from dataclasses import dataclass

from pidm_bench.core.errors import UnknownNameError


@dataclass(frozen=True)
class SplitSpec:
    """A split is the trajectories ``first_index .. first_index + size - 1`` of the random
    streams seeded ``seed``; train and val are two slices of one seed-42 stream."""

    name: str
    seed: int
    first_index: int
    size: int
    ranges: str  # which parameter ranges it draws from: "id" or "ood"

    @property
    def indices(self) -> range:
        return range(self.first_index, self.first_index + self.size)


SPLITS: dict[str, SplitSpec] = {
    "train": SplitSpec("train", 42, 0, 900, "id"),
    "val": SplitSpec("val", 42, 900, 100, "id"),
    "id": SplitSpec("id", 43, 0, 30, "id"),
    "ood": SplitSpec("ood", 44, 0, 30, "ood"),
}
TEST_SPLITS = ("id", "ood")
TRAINING_SPLITS = ("train", "val")


def get_split(name: str) -> SplitSpec:
    try:
        return SPLITS[name]
    except KeyError:
        raise UnknownNameError("split", name, list(SPLITS)) from None
