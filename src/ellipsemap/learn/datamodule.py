"""The sparse synthetic dataset as a LightningDataModule, a whole batch per item.

No per-sample Python anywhere: a sampler yields the index array of a whole batch, the dataset
densifies it in one :meth:`SparseSplit.gather` call (misses and beams outside the scan's run
are 0, the CNN's input convention), and the DataLoader runs with ``batch_size=None``.
The normalisation itself runs inside the net (:class:`ellipsemap.learn.models.Normalizer`), so
batches are raw ranges in metres; its parameters are fitted here, on the training scans only.

An epoch is ``epoch_scans`` scans (all of the training scans by default). When it is smaller,
consecutive epochs walk on through one seeded permutation of the training scans (a new one per
pass), so a short, time-budgeted run sees fresh scans every epoch and still has per-epoch curves.
The order depends only on ``(seed, epoch)``: a resumed run draws what the killed one would have.
Under DDP each rank takes every ``world_size``-th batch.
"""

from __future__ import annotations

import math

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, Sampler

from ellipsemap.data.store import SparseSplit
from ellipsemap.learn import normalization

EVAL_SPLITS = ("train", "val", "test")  # order of the dataloaders of the final evaluation


class BatchGather(Dataset):
    """``dataset[indices] -> (ranges (B, n_beams) float32, params (B, 5) float32)``, misses 0."""

    def __init__(self, split: SparseSplit):
        self.split = split

    def __len__(self):
        return len(self.split)

    def __getitem__(self, idx):
        ranges, params = self.split.gather(idx, fill=0.0)
        return torch.from_numpy(ranges), torch.from_numpy(params)


class EpochBatchSampler(Sampler):
    """Index arrays of whole batches.

    ``shuffle``: epoch ``e`` takes positions ``[e * epoch_scans, (e + 1) * epoch_scans)`` of the
    concatenation of seeded permutations of ``range(n)`` (one per pass), in batches of
    ``batch_size`` (the last partial one dropped when ``drop_last``), and ``rank`` of
    ``world_size`` keeps batches ``rank, rank + world_size, ...`` (truncated to a multiple of
    ``world_size`` batches: DDP ranks step together). Otherwise (evaluation) ``rank`` takes the
    scans ``rank, rank + world_size, ...`` of ``0 .. n - 1`` in batches of ``batch_size``: every
    rank gets a share within one scan of the others', and none is left without a batch while
    ``n >= world_size``; one rank is the whole split.
    """

    def __init__(
        self,
        n: int,
        batch_size: int,
        *,
        shuffle: bool,
        epoch_scans: int | None = None,
        drop_last: bool = False,
        seed: int = 0,
        rank: int = 0,
        world_size: int = 1,
    ):
        if n <= 0 or batch_size <= 0:
            raise ValueError(f"need n > 0 and batch_size > 0 (got n={n}, batch_size={batch_size})")
        self.n, self.batch_size, self.shuffle, self.drop_last = n, batch_size, shuffle, drop_last
        self.epoch_scans = n if epoch_scans is None else int(epoch_scans)
        self.seed, self.rank, self.world_size = seed, rank, world_size
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:  # Lightning calls this before every epoch
        self.epoch = int(epoch)

    def _n_batches_total(self) -> int:
        size = self.epoch_scans
        if self.drop_last:  # training: every rank the same number of full batches (DDP steps together)
            return size // self.batch_size // self.world_size * self.world_size
        return math.ceil(size / self.batch_size)

    def _share(self) -> np.ndarray:
        """Evaluation: this rank's scans."""
        return np.arange(self.rank, self.n, self.world_size)

    def __len__(self) -> int:
        if not self.shuffle:
            return math.ceil(len(self._share()) / self.batch_size)
        return len(range(self.rank, self._n_batches_total(), self.world_size))

    def _order(self) -> np.ndarray:
        start = self.epoch * self.epoch_scans
        pos = np.arange(start, start + self.epoch_scans, dtype=np.int64)
        passes, within = pos // self.n, pos % self.n
        order = np.empty_like(pos)
        for p in np.unique(passes):
            perm = np.random.default_rng([self.seed, int(p)]).permutation(self.n)
            sel = passes == p
            order[sel] = perm[within[sel]]
        return order

    def __iter__(self):
        if not self.shuffle:
            share = self._share()
            for b in range(0, len(share), self.batch_size):
                yield share[b : b + self.batch_size]
            return
        order = self._order()
        n_total = self._n_batches_total()
        for b in range(self.rank, n_total, self.world_size):
            yield order[b * self.batch_size : (b + 1) * self.batch_size]


class ScanDataModule(L.LightningDataModule):
    """Train / val / test of the dataset at ``root`` (see the module docstring).

    Every argument but ``root`` comes from the config (:func:`ellipsemap.learn.fit.build_datamodule`:
    ``cfg.train``, and ``cfg.model``'s input choices), so none has a default here.
    ``n_train``, ``n_val``, ``n_test``: the first scans of each split used (None = all);
    ``n_eval_train``: the first training scans evaluated at the end (metrics on a subsample).
    ``setup`` fits :attr:`normalization` (a dict, see :mod:`ellipsemap.learn.normalization`) on the
    training scans.
    """

    def __init__(
        self,
        root,
        *,
        batch_size: int,
        eval_batch_size: int,
        n_train: int | None,
        epoch_scans: int | None,
        n_val: int | None,
        n_test: int | None,
        n_eval_train: int | None,
        normalization: str,
        miss: str,
        relative,
        num_workers: int,
        seed: int,
    ):
        super().__init__()
        self.root = str(root)
        self.batch_size, self.eval_batch_size = int(batch_size), int(eval_batch_size)
        self.n_train, self.epoch_scans = n_train, epoch_scans
        self.n_val, self.n_test, self.n_eval_train = n_val, n_test, n_eval_train
        self.normalization_kind, self.miss, self.relative = normalization, miss, tuple(relative)
        self.num_workers, self.seed = int(num_workers), int(seed)
        self.splits: dict[str, SparseSplit] = {}
        self.normalization: dict | None = None

    # --- data ---------------------------------------------------------------------------------
    def setup(self, stage: str | None = None) -> None:
        if "train" not in self.splits:
            self.splits["train"] = SparseSplit.open(self.root, "train", limit=self.n_train)
            self.splits["val"] = SparseSplit.open(self.root, "val", limit=self.n_val)
            self.splits["test"] = SparseSplit.open(self.root, "test", limit=self.n_test)
            for name, split in self.splits.items():
                if len(split) == 0:
                    raise ValueError(f"the {name} split of {self.root} is empty")
            self.normalization = normalization.fit(
                self.splits["train"], self.normalization_kind, self.miss, self.relative
            )

    @property
    def geometry(self):
        self.setup()
        return self.splits["train"].geometry

    def _rank(self):
        trainer = getattr(self, "trainer", None)
        return (trainer.global_rank, trainer.world_size) if trainer is not None else (0, 1)

    def _loader(self, split: SparseSplit, batch_size: int, *, shuffle: bool, limit=None):
        rank, world = self._rank()
        n = len(split) if limit is None else min(int(limit), len(split))
        sampler = EpochBatchSampler(
            n,
            batch_size,
            shuffle=shuffle,
            drop_last=shuffle,
            epoch_scans=self.epoch_scans if shuffle else None,
            seed=self.seed,
            rank=rank,
            world_size=world,
        )
        return DataLoader(
            BatchGather(split),
            sampler=sampler,
            batch_size=None,
            num_workers=self.num_workers,
            persistent_workers=self.num_workers > 0,
            pin_memory=torch.cuda.is_available(),
        )

    def train_dataloader(self):
        return self._loader(self.splits["train"], self.batch_size, shuffle=True)

    def val_dataloader(self):
        return self._loader(self.splits["val"], self.eval_batch_size, shuffle=False)

    def test_dataloader(self):
        """The final evaluation: ``[train subsample, val, test]`` (order :data:`EVAL_SPLITS`)."""
        return [
            self._loader(self.splits["train"], self.eval_batch_size, shuffle=False, limit=self.n_eval_train),
            self._loader(self.splits["val"], self.eval_batch_size, shuffle=False),
            self._loader(self.splits["test"], self.eval_batch_size, shuffle=False),
        ]

    def eval_sizes(self) -> dict:
        self.setup()
        n_train = len(self.splits["train"])
        return {
            "train": n_train if self.n_eval_train is None else min(self.n_eval_train, n_train),
            "val": len(self.splits["val"]),
            "test": len(self.splits["test"]),
        }
