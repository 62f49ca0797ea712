"""The public table of seed splits (docs/protocol.md, "Seeds"), used by everything that picks seeds.

| split | seeds | what for |
|---|---|---|
| ``train`` | [0, 1,000,000) | RL training, and anything fitted |
| ``tune`` | [1,000,000, 1,500,000) | choosing parameters and checkpoints |
| ``test`` | [1,500,000, 2,000,000) | every number the project reports |

Nothing is chosen on test seeds. ``dpf-gym compare`` runs on ``test`` by default; its
``--seed`` is an offset within the split (``--split tune --seed 10`` starts at seed
1,000,010). A sentence that quotes a result names its split.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["SPLITS", "Split", "SplitError", "split_of", "split_seeds"]


@dataclass(frozen=True)
class Split:
    """A named half-open range of seeds ``[start, stop)``."""

    name: str
    start: int
    stop: int
    purpose: str

    def __contains__(self, seed: object) -> bool:
        return isinstance(seed, int) and self.start <= seed < self.stop

    @property
    def size(self) -> int:
        return self.stop - self.start


#: name -> split, in order
SPLITS: dict[str, Split] = {
    "train": Split("train", 0, 1_000_000, "RL training and anything fitted"),
    "tune": Split("tune", 1_000_000, 1_500_000, "choosing parameters and checkpoints"),
    "test": Split("test", 1_500_000, 2_000_000, "every reported number"),
}


class SplitError(ValueError):
    """An unknown split name, or seeds that do not fit in their split."""


def split_seeds(name: str, count: int, offset: int = 0) -> list[int]:
    """``count`` consecutive seeds of split ``name``, from ``offset`` within it.

    Raises:
        SplitError: unknown split (the message lists them), or the seeds overrun it.
    """
    try:
        split = SPLITS[name]
    except KeyError:
        raise SplitError(f"unknown seed split {name!r}; valid splits: {list(SPLITS)}") from None
    if offset < 0 or count < 0 or offset + count > split.size:
        raise SplitError(
            f"{count} seeds from offset {offset} do not fit in split {name!r} "
            f"({split.size} seeds, [{split.start}, {split.stop}))"
        )
    return list(range(split.start + offset, split.start + offset + count))


def split_of(seed: int) -> str | None:
    """The name of the split holding ``seed`` (None for a seed beyond every split)."""
    for split in SPLITS.values():
        if seed in split:
            return split.name
    return None
