"""Synthetic data: the paper's distribution, sharded seeded generation, sparse storage, readers."""

from ellipsemap.data.store import SparseSplit, load_split, read_card

__all__ = ["SparseSplit", "load_split", "read_card"]
