"""Training data from one or more sample stores (local or S3), split by object.

:class:`StoreDataset` is a PyTorch ``IterableDataset`` yielding
``(depth (1, H, W) float32 metres Z-compensated, grasp (6,) float32)``:

* whole shards are read at a time (one zarr shard = one request per array);
* each epoch shuffles the shard order (seeded by ``seed`` and the epoch) and the
  samples within a buffer of ``shuffle_shards`` shards;
* depth is decoded to float metres and Z-compensated exactly as at inference
  (``shared.inference.zcomp.z_compensate``: valid pixels shifted to mean 0.42 m),
  the label's z is shifted by the same amount;
* with DataLoader ``num_workers > 0`` each worker opens the stores itself (lazily,
  never pickled) and reads a disjoint share of the shards; use a spawn or
  forkserver context (:func:`make_loader` does) since fsspec/s3fs are not fork-safe;
* the train / validation split is by object: a seeded share of the object ids of
  all stores is held out, so validation measures unknown objects.

Only shards with a completion marker are used (a store still being written is
read as far as it is complete). Every complete shard is checked first (its marker count,
that it decodes, its digest: :func:`check_stores`); a damaged store is refused with a
:class:`StoreError` naming the shards, never trained on (a deleted chunk file would read
as all-zero images).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from torch.utils.data import DataLoader, IterableDataset, get_worker_info

from shared.errors import InvalidInput, StoreError
from shared.home import apply_forwarded_env, forwarded_env
from shared.inference.anchor import POSITIONS, position_offset
from shared.inference.zcomp import Z_TARGET_M, z_compensate
from shared.rendering.noise import apply_noise
from shared.store import schema
from training.config import AugmentConfig

if TYPE_CHECKING:
    from shared.store.reader import SampleStore


@dataclass(frozen=True)
class ShardPlan:
    """One shard's share of a split: store number, shard index, kept offsets (n,) within the shard."""

    store: int
    shard: int
    keep: np.ndarray


@dataclass(frozen=True)
class ObjectSplit:
    """Object ids (``store_id/object_id``) of the training and validation sides."""

    train: tuple[str, ...]
    val: tuple[str, ...]


def _open(url: str) -> SampleStore:
    from shared.store.reader import SampleStore

    return SampleStore(url)


_CHECKED: set[tuple[str, tuple[int, ...]]] = set()  # (url, complete shards) already checked in this process


def check_stores(urls: Sequence[str]) -> None:
    """Refuse damaged stores: :class:`StoreError` naming every damaged shard of every store in ``urls``.

    Reads each complete shard once (about one epoch of reading); a store checked before in this process
    with the same complete shards is not read again.
    """
    from shared.store.verify import damaged_shards

    problems = []
    for url in urls:
        store = _open(url)
        key = (store.url, tuple(store.completed_shards()))
        if key in _CHECKED:
            continue
        damaged = damaged_shards(store.url)
        if damaged:
            listed = "; ".join(f"shard {i}: {p.rstrip('.')}" for i, p in sorted(damaged.items())[:10])
            more = f" (and {len(damaged) - 10} more)" if len(damaged) > 10 else ""
            problems.append(f"{store.url} has {len(damaged)} damaged shard(s) {sorted(damaged)[:20]}: "
                            f"{listed}{more}")
        else:
            _CHECKED.add(key)
    if problems:
        raise StoreError("refusing to train on a damaged store: " + " | ".join(problems)
                         + ". Rerun the generate command to regenerate them (`depthgrasp store verify URL` "
                         "lists them)")


def _object_keys(store: SampleStore) -> list[str]:
    """One identity string per object index of ``store``: the catalogue id (same object = same id)."""
    return [str(obj.id or obj.name or f"{store.url}#{i}") for i, obj in enumerate(store.meta.objects)]


def split_objects(object_ids: Sequence[str], val_fraction: float, seed: int) -> ObjectSplit:
    """Hold out ``round(val_fraction * n)`` of the distinct ``object_ids`` (at least 1 when n >= 2 and the
    fraction is positive), chosen by a seeded permutation of the sorted ids."""
    ids = sorted(set(object_ids))
    n_val = int(round(val_fraction * len(ids)))
    if val_fraction > 0 and len(ids) >= 2:
        n_val = min(max(n_val, 1), len(ids) - 1)
    else:
        n_val = 0
    order = np.random.default_rng(seed).permutation(len(ids))
    val = tuple(sorted(ids[i] for i in order[:n_val]))
    train = tuple(sorted(set(ids) - set(val)))
    return ObjectSplit(train, val)


def _check_urls(urls: Sequence[str] | str) -> tuple[str, ...]:
    """The store URLs of a list or a comma list; InvalidInput when there is none."""
    if isinstance(urls, str):
        urls = [u for u in urls.split(",") if u.strip()]
    if not urls:
        raise InvalidInput("no sample store given")
    return tuple(str(u) for u in urls)


def _describe_store(store: SampleStore) -> dict:
    """The record of one training store (``TrainResult.datasets``); StoreError when nothing is complete."""
    done = store.completed_shards()
    if not done:
        raise StoreError(f"{store.url} has no complete shard yet")
    return {
        "url": store.url,
        "num_samples": store.num_samples,
        "complete_shards": len(done),
        "num_shards": store.num_shards,
        "seed": store.meta.seed,
        "num_objects": len(store.meta.objects),
        "camera": store.meta.camera,  # the network's camera (training.predictor)
        "hand": store.meta.hand,
    }


def _shard_plans(s: int, store: SampleStore, keys: list[str], wanted: set[str]) -> list[ShardPlan]:
    """The samples of store number ``s`` whose object key is in ``wanted``, one plan per complete shard
    (an object index out of range counts as not wanted)."""
    in_split = np.array([k in wanted for k in keys] + [False], dtype=bool)
    obj_index = np.asarray(store.array(schema.OBJECT_INDEX)[...])
    obj_index = np.where((obj_index >= 0) & (obj_index < len(keys)), obj_index, len(keys))
    plans = []
    for shard in store.completed_shards():
        start, stop = store.shard_bounds(shard)
        keep = np.nonzero(in_split[obj_index[start:stop]])[0]
        if keep.size:
            plans.append(ShardPlan(s, shard, keep))
    return plans


class StoreDataset(IterableDataset):
    """Samples of ``split`` ("train", "val" or "all") from the stores ``urls``.

    ``val_fraction`` and ``split_seed`` choose the held-out objects (identical for
    "train" and "val" with the same arguments). ``seed`` + the epoch (see
    :meth:`set_epoch`) fix the shuffle and the noise. ``noise`` (never on "val") adds
    sensor noise (``shared.rendering.noise``). ``check`` (default) refuses damaged stores first
    (:func:`check_stores`). ``position`` "centroid": the label's x, y relative to the centroid of the
    (Z-compensated) object points (:mod:`shared.inference.anchor`; "camera", the default, as in the paper).
    Yields ``(depth (1, H, W) float32, grasp (6,) float32)``; samples
    without a valid pixel are skipped.
    """

    def __init__(
        self,
        urls: Sequence[str] | str,
        split: str = "train",
        val_fraction: float = 0.2,
        split_seed: int = 0,
        seed: int = 0,
        shuffle: bool | None = None,
        shuffle_shards: int = 8,
        noise: AugmentConfig | None = None,
        z_target: float = Z_TARGET_M,
        check: bool = True,
        position: str = "camera",
    ):
        self.urls = _check_urls(urls)
        if split not in ("train", "val", "all"):
            raise InvalidInput(f"split must be train, val or all, got {split!r}")
        self.split_name = split
        self.seed = int(seed)
        self.shuffle = (split == "train") if shuffle is None else bool(shuffle)
        self.shuffle_shards = max(1, int(shuffle_shards))
        self.noise = None if split == "val" else noise
        self.z_target = float(z_target)
        self.epoch = 0
        self._stores: list | None = None
        # the store settings of this process, re-applied in workers (a forkserver started earlier lacks them)
        self._env = forwarded_env()
        if check:
            check_stores(self.urls)
        stores = [_open(u) for u in self.urls]
        self.datasets = [_describe_store(store) for store in stores]
        keys_per_store = [_object_keys(store) for store in stores]
        all_ids = [k for keys in keys_per_store for k in keys]
        self.object_split = split_objects(all_ids, val_fraction, split_seed)
        if split == "all":
            wanted = set(all_ids)
        else:
            wanted = set(self.object_split.val if split == "val" else self.object_split.train)
        self.plans = [plan for s, store in enumerate(stores)
                      for plan in _shard_plans(s, store, keys_per_store[s], wanted)]
        self.num_samples = int(sum(p.keep.size for p in self.plans))
        self.height, self.width = (int(v) for v in stores[0].array(schema.DEPTH).shape[1:])
        self.position = position
        self.camera = stores[0].camera  # every store of a run has the network's camera
        if position not in POSITIONS:
            raise InvalidInput(f"unknown position target {position!r}; choose one of {', '.join(POSITIONS)}")

    def __len__(self) -> int:
        return self.num_samples

    def set_epoch(self, epoch: int) -> None:
        """Select the shuffle (and noise) of ``epoch``; call before iterating."""
        self.epoch = int(epoch)

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_stores"] = None  # opened lazily in each worker process
        return state

    def _store(self, i: int) -> SampleStore:
        if self._stores is None:
            if get_worker_info() is not None:
                apply_forwarded_env(self._env)
            self._stores = [None] * len(self.urls)
        if self._stores[i] is None:
            self._stores[i] = _open(self.urls[i])
        return self._stores[i]

    def _my_plans(self) -> tuple[list[ShardPlan], int]:
        info = get_worker_info()
        worker, workers = (0, 1) if info is None else (info.id, info.num_workers)
        order = np.arange(len(self.plans))
        if self.shuffle:
            order = np.random.default_rng([self.seed, self.epoch]).permutation(len(self.plans))
        return [self.plans[i] for i in order[worker::workers]], worker

    def __iter__(self) -> Iterator[tuple[torch.Tensor, torch.Tensor]]:
        plans, worker = self._my_plans()
        rng = np.random.default_rng([self.seed, self.epoch, worker, 1])
        for start in range(0, len(plans), self.shuffle_shards):
            depth, grasp = self._load(plans[start : start + self.shuffle_shards])
            order = rng.permutation(len(grasp)) if self.shuffle else np.arange(len(grasp))
            for i in order:
                sample = self._sample(depth[i], grasp[i], rng)
                if sample is not None:
                    yield sample

    def _load(self, plans: list[ShardPlan]) -> tuple[np.ndarray, np.ndarray]:
        """Raw uint16 depth (n, H, W) and labels (n, 6) of the kept samples of ``plans``."""
        depths, grasps = [], []
        for p in plans:
            data = _read_shard(self._store(p.store), p.shard)
            depths.append(data[schema.DEPTH][p.keep])
            grasps.append(np.asarray(data[schema.GRASP], dtype=np.float32)[p.keep])
        return np.concatenate(depths), np.concatenate(grasps)

    def _sample(self, raw: np.ndarray, grasp: np.ndarray, rng: np.random.Generator) -> tuple | None:
        depth = schema.decode_depth(raw)
        if self.noise is not None and rng.random() < self.noise.probability:
            depth = apply_noise(depth, self.noise.sensor, rng)
        if not (depth > 0).any():
            return None
        shifted, label = self.target(depth, grasp)
        return torch.from_numpy(shifted[None]), torch.from_numpy(label.astype(np.float32))

    def target(self, depth: np.ndarray, grasp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The network's input (H, W) float32 and label (6,) float64 of a depth (H, W) m with a valid
        pixel and its grasp (6,): Z-compensated, the position relative to :attr:`position`'s origin."""
        shifted, shift = z_compensate(depth, self.z_target)
        label = np.asarray(grasp, dtype=np.float64).copy()
        label[2] -= shift
        if self.position != "camera":
            label[:3] -= position_offset(shifted, self.camera, self.position)
        return shifted, label


def _read_shard(store: SampleStore, shard: int) -> dict:
    """Raw depth and labels of one shard; a shard damaged since the check is a StoreError naming it."""
    try:
        return store.read_shard(shard, names=(schema.DEPTH, schema.GRASP), raw_depth=True)
    except StoreError:
        raise
    except Exception as exc:  # a chunk that no longer decodes (truncated, flipped)
        raise StoreError(f"{store.url}: shard {shard} cannot be read ({type(exc).__name__}: {exc}); "
                         "rerun the generate command to regenerate it") from None


def label_statistics(dataset: StoreDataset, max_samples: int = 2048, seed: int = 0) -> np.ndarray:
    """Mean Z-compensated label (6,) over at most ``max_samples`` samples of ``dataset`` (seeded subsample).

    Used to start the network at the mean grasp and as the "predict the mean" baseline.
    """
    if dataset.num_samples == 0:
        raise StoreError("the training split is empty")
    rng = np.random.default_rng(seed)
    total = np.zeros(6, dtype=np.float64)
    count = 0
    budget = max_samples
    for p in rng.permutation(len(dataset.plans)):
        plan = dataset.plans[p]
        data = _read_shard(dataset._store(plan.store), plan.shard)
        take = plan.keep if plan.keep.size <= budget else rng.choice(plan.keep, budget, replace=False)
        for i in take:
            depth = schema.decode_depth(data[schema.DEPTH][i])
            if not (depth > 0).any():
                continue
            total += dataset.target(depth, data[schema.GRASP][i])[1]
            count += 1
        budget -= take.size
        if budget <= 0:
            break
    if count == 0:
        raise StoreError("no training sample has a valid depth pixel")
    return (total / count).astype(np.float32)


def make_loader(
    dataset: StoreDataset,
    batch_size: int,
    workers: int = 0,
    drop_last: bool = False,
    prefetch_factor: int = 4,
) -> DataLoader:
    """A DataLoader over ``dataset``; workers use the forkserver context (fsspec is not fork-safe)."""
    kw: dict[str, Any] = {}
    if workers > 0:
        import multiprocessing as mp

        kw = dict(
            multiprocessing_context=mp.get_context("forkserver"),
            prefetch_factor=prefetch_factor,
            persistent_workers=False,
        )
    return DataLoader(dataset, batch_size=batch_size, num_workers=workers, drop_last=drop_last, **kw)


def steps_per_epoch(num_samples: int, batch_size: int, drop_last: bool) -> int:
    """Number of batches of one epoch."""
    return num_samples // batch_size if drop_last else math.ceil(num_samples / batch_size)
