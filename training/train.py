"""``train(config) -> TrainResult``: one training run, with validation, checkpoints and the registry.

The CLI (``depthgrasp train``) and the Celery task (``workers.train_task``) both
call :func:`train`; they render what it reports to ``progress`` (:mod:`shared.progress`:
``progress(done, total, stage=..., **info)``):

* ``stage="start"``: epochs done (a resume) / epochs; ``model_id``, ``epochs``, ``steps`` (per epoch),
  ``train_samples``, ``val_samples``, ``start_epoch``, ``device``, ``root``
* ``stage="step"`` every ``log_every`` steps: optimiser steps / ``epochs * steps``; ``epoch`` (1-based),
  ``step`` (within the epoch), ``steps``, ``loss``, ``samples_per_s``
* ``stage="epoch"`` after each epoch's validation and checkpoint: epochs done / epochs; the metrics
* ``stage="done"``: epochs / epochs; ``model_id`` and the metrics

(:func:`shared.progress.events_to` turns them into ``{"event": stage, "done", "total", ...}`` dicts.)

Every epoch ends with a checkpoint ``ROOT/ID/checkpoint.pt`` (model, optimizer,
scheduler, epoch, RNG states, history) written atomically; ``resume`` restores
all of it, and since the data order is a pure function of (seed, epoch) a
resumed run continues exactly as an uninterrupted one would.
"""

from __future__ import annotations

import csv
import io
import math
import os
import random
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from shared.errors import InvalidInput, NotFound
from shared.progress import Progress, report
from training.config import TrainConfig
from training.data import StoreDataset, label_statistics, make_loader, steps_per_epoch
from training.loss import geodesic_loss, grasp_errors, paper_loss
from training.nets import build_net, count_parameters, grasp_to_target, output_to_grasp, set_output_bias
from training.registry import CHECKPOINT, LOG, ModelRecord, ModelRegistry, code_version, new_model_id, now_iso


@dataclass
class TrainResult:
    """Outcome of :func:`train`: the model id, the registry root and the last epoch's metrics."""

    model_id: str
    root: str
    record: ModelRecord
    metrics: dict[str, float] = field(default_factory=dict)
    history: list[dict[str, float]] = field(default_factory=list)


def select_device(name: str) -> torch.device:
    """``auto`` -> cuda when available, else cpu; ``cuda`` without a GPU is an input error."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise InvalidInput("--device cuda was asked for but no CUDA GPU is available")
    return torch.device(name)


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)  # noqa: NPY002 - third-party code may use the legacy global RNG
    torch.manual_seed(seed)


def _loss_fn(config: TrainConfig) -> Callable[[torch.Tensor, torch.Tensor], torch.Tensor]:
    if config.rotation == "6d":
        return lambda pred, target: geodesic_loss(pred, target, config.theta, config.omega,
                                                  config.jaw_symmetric)
    return lambda pred, target: paper_loss(pred, target, config.theta, config.omega, config.wrap_angles)


def _lr_lambda(config: TrainConfig, total_steps: int) -> Callable[[int], float]:
    if config.lr_schedule == "constant":
        return lambda step: 1.0
    warmup = min(100, max(1, total_steps // 20))

    def f(step: int) -> float:
        if step < warmup:
            return (step + 1) / warmup
        progress = min(1.0, (step - warmup) / max(1, total_steps - warmup))
        return 0.02 + 0.98 * 0.5 * (1.0 + math.cos(math.pi * progress))

    return f


@torch.no_grad()
def evaluate(
    net: torch.nn.Module, loader: Iterable[tuple[torch.Tensor, torch.Tensor]], config: TrainConfig,
    device: torch.device, label_mean: torch.Tensor | None = None
) -> dict[str, float]:
    """Validation metrics over ``loader``: loss, mean position error (mm), mean geodesic rotation error (deg),
    and the same errors of the "predict the mean training grasp" baseline (``baseline_*``)."""
    net.eval()
    loss_fn = _loss_fn(config)
    n, loss_sum, pos_sum, rot_sum, bpos_sum, brot_sum = 0, 0.0, 0.0, 0.0, 0.0, 0.0
    for depth, grasp in loader:
        depth, grasp = depth.to(device), grasp.to(device)
        out = net(depth)
        b = grasp.shape[0]
        loss_sum += float(loss_fn(out, grasp_to_target(grasp, config.rotation))) * b
        pos, rot = grasp_errors(output_to_grasp(out, config.rotation), grasp, config.jaw_symmetric)
        pos_sum += float(pos.sum())
        rot_sum += float(rot.sum())
        if label_mean is not None:
            bpos, brot = grasp_errors(label_mean.to(device).expand(b, 6), grasp, config.jaw_symmetric)
            bpos_sum += float(bpos.sum())
            brot_sum += float(brot.sum())
        n += b
    if n == 0:
        return {}
    metrics = {
        "val_loss": loss_sum / n,
        "val_pos_mm": pos_sum / n * 1000.0,
        "val_rot_deg": math.degrees(rot_sum / n),
        "val_samples": float(n),
    }
    if label_mean is not None:
        metrics["baseline_pos_mm"] = bpos_sum / n * 1000.0
        metrics["baseline_rot_deg"] = math.degrees(brot_sum / n)
    return metrics


def _log_csv(history: list[dict[str, float]]) -> bytes:
    keys: list[str] = []
    for row in history:
        keys.extend(k for k in row if k not in keys)
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=keys)
    writer.writeheader()
    writer.writerows(history)
    return buf.getvalue().encode()


def _find_resume(registry: ModelRegistry, config: TrainConfig) -> str:
    if config.model_id is not None:
        if not registry.exists(config.model_id, CHECKPOINT):
            raise NotFound(f"cannot resume {config.model_id!r}: no checkpoint in {registry.root}")
        return config.model_id
    running = [r for r in registry.list("running") if registry.exists(r.id, CHECKPOINT)]
    if not running:
        raise NotFound(f"nothing to resume: no unfinished run with a checkpoint in {registry.root}")
    return running[-1].id


@dataclass
class _Run:
    """The state of one run that the epochs carry on: network, optimiser, schedule, record, history."""

    config: TrainConfig
    model_id: str
    registry: ModelRegistry
    device: torch.device
    net: torch.nn.Module
    optimizer: torch.optim.Optimizer
    scheduler: torch.optim.lr_scheduler.LambdaLR
    steps: int  # optimiser steps per epoch
    drop_last: bool
    record: ModelRecord | None = None
    label_mean: torch.Tensor | None = None
    start_epoch: int = 0
    global_step: int = 0
    history: list[dict[str, float]] = field(default_factory=list)


def train(config: TrainConfig, progress: Progress | None = None) -> TrainResult:
    """Train network ``config.arch`` on ``config.data``; returns the registered model. See the module doc."""
    if config.threads:
        torch.set_num_threads(config.threads)
    device = select_device(config.device)
    registry = ModelRegistry(config.out)
    seed_everything(config.seed)
    train_ds, val_ds = _datasets(config)
    model_id, checkpoint, record = _resolve_run(registry, config)
    config = config.model_copy(update={"model_id": model_id})
    run = _build(config, model_id, registry, device, len(train_ds))
    if checkpoint is None:
        _initialise(run, train_ds, val_ds)
    else:
        _restore(run, checkpoint, record)
    _to_device(run)
    train_loader = make_loader(train_ds, config.batch_size, config.workers, drop_last=run.drop_last)
    val_loader = make_loader(val_ds, config.batch_size, min(config.workers, 1)) if len(val_ds) else None
    report(progress, run.start_epoch, config.epochs, stage="start", model_id=model_id, epochs=config.epochs,
           steps=run.steps, train_samples=len(train_ds), val_samples=len(val_ds), start_epoch=run.start_epoch,
           device=str(device), root=registry.root)
    metrics: dict[str, float] = dict(run.history[-1]) if run.history else {}
    for epoch in range(run.start_epoch, config.epochs):
        train_ds.set_epoch(epoch)
        metrics = _train_epoch(run, train_loader, epoch, progress)
        if val_loader is not None:
            metrics.update(evaluate(run.net, val_loader, config, device, run.label_mean))
        run.history.append(metrics)
        _save_epoch(run, epoch, metrics)
        report(progress, epoch + 1, config.epochs, stage="epoch", **metrics)
    return _finish(run, metrics, progress)


def _datasets(config: TrainConfig) -> tuple[StoreDataset, StoreDataset]:
    """The training and validation sides of ``config.data``; InvalidInput when training has no sample."""
    train_ds = StoreDataset(config.data, "train", config.val_fraction, config.split_seed, config.seed,
                            shuffle_shards=config.shuffle_shards, noise=config.noise,
                            position=config.position)
    val_ds = StoreDataset(config.data, "val", config.val_fraction, config.split_seed, config.seed,
                          position=config.position)
    if len(train_ds) == 0:
        raise InvalidInput("the training split is empty (every object was held out for validation?)")
    return train_ds, val_ds


#: settings a resumed run must share with the run that wrote the checkpoint
_RESUME_FIXED = ("arch", "rotation", "net_kwargs", "data", "seed", "split_seed", "val_fraction", "batch_size",
                 "position", "jaw_symmetric")


def _resolve_run(registry: ModelRegistry, config: TrainConfig) -> tuple[str, dict | None, ModelRecord | None]:
    """The run's model id, and for ``resume`` its checkpoint and record (status running again)."""
    if not config.resume:
        model_id = config.model_id or new_model_id(config.arch)
        if registry.exists(model_id):
            raise InvalidInput(f"model {model_id!r} already exists in {registry.root} (use --resume)")
        return model_id, None, None
    model_id = _find_resume(registry, config)
    checkpoint = registry.load_torch(model_id, CHECKPOINT)
    saved = TrainConfig.build(**checkpoint["config"])
    for key in _RESUME_FIXED:
        if getattr(saved, key) != getattr(config, key):
            raise InvalidInput(
                f"cannot resume {model_id}: {key} was {getattr(saved, key)!r}, now {getattr(config, key)!r}"
            )
    return model_id, checkpoint, registry.get(model_id).model_copy(update={"status": "running"})


def _build(config: TrainConfig, model_id: str, registry: ModelRegistry, device: torch.device,
           train_samples: int) -> _Run:
    """A fresh network, its Adam optimiser and learning-rate schedule over every epoch's steps."""
    net = build_net(config.arch, rotation=config.rotation, **config.net_kwargs)
    drop_last = train_samples > config.batch_size
    steps = steps_per_epoch(train_samples, config.batch_size, drop_last)
    if config.max_steps_per_epoch:
        steps = min(steps, config.max_steps_per_epoch)
    optimizer = torch.optim.Adam(net.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    scheduler = torch.optim.lr_scheduler.LambdaLR(optimizer, _lr_lambda(config, steps * config.epochs))
    return _Run(config, model_id, registry, device, net, optimizer, scheduler, steps, drop_last)


def _initialise(run: _Run, train_ds: StoreDataset, val_ds: StoreDataset) -> None:
    """A new run: the label mean (and the output bias from it), the first record in the registry."""
    config = run.config
    label_mean = torch.from_numpy(label_statistics(train_ds, seed=config.seed))
    if config.init_output_bias:
        set_output_bias(run.net, grasp_to_target(label_mean[None], config.rotation)[0])
    run.label_mean = label_mean
    run.record = ModelRecord(
        id=run.model_id, arch=config.arch, rotation=config.rotation, net_kwargs=dict(config.net_kwargs),
        num_parameters=count_parameters(run.net), config=config.model_dump(mode="json"),
        datasets=train_ds.datasets, label_mean=label_mean.tolist(), created=now_iso(),
        code_version=code_version(),
        split={
            "train_objects": list(train_ds.object_split.train),
            "val_objects": list(val_ds.object_split.val),
            "train_samples": len(train_ds),
            "val_samples": len(val_ds),
        },
    )
    run.registry.save_record(run.record)


def _restore(run: _Run, checkpoint: dict, record: ModelRecord | None) -> None:
    """A resumed run: network, optimiser, schedule, RNG, epoch, step and history from ``checkpoint``."""
    run.net.load_state_dict(checkpoint["model"])
    run.optimizer.load_state_dict(checkpoint["optimizer"])
    run.scheduler.load_state_dict(checkpoint["scheduler"])
    torch.set_rng_state(checkpoint["torch_rng"])
    run.start_epoch, run.global_step = int(checkpoint["epoch"]), int(checkpoint["global_step"])
    run.history = list(checkpoint["history"])
    run.label_mean = torch.tensor(checkpoint["label_mean"], dtype=torch.float32)
    run.record = record


def _to_device(run: _Run) -> None:
    """Move the network and the optimiser state (but its step counts) to the run's device."""
    run.net.to(run.device)
    for state in run.optimizer.state.values():
        for k, v in state.items():
            if torch.is_tensor(v) and k != "step":
                state[k] = v.to(run.device)


def _train_epoch(run: _Run, loader: Iterable[tuple[torch.Tensor, torch.Tensor]], epoch: int,
                 progress: Progress | None) -> dict[str, float]:
    """One pass over ``loader`` (at most ``max_steps_per_epoch`` steps); ``step`` reports every
    ``log_every`` steps. Returns the epoch's training metrics (epoch, train_loss, samples/s, lr)."""
    config, net, device = run.config, run.net, run.device
    loss_fn = _loss_fn(config)
    net.train()
    t0 = time.perf_counter()
    seen, loss_sum, step = 0, 0.0, 0
    total_steps = run.steps * config.epochs
    t_window, seen_window = t0, 0
    for depth, grasp in loader:
        if depth.shape[0] < 2:  # BatchNorm cannot train on one sample
            continue
        depth, grasp = depth.to(device, non_blocking=True), grasp.to(device, non_blocking=True)
        loss = loss_fn(net(depth), grasp_to_target(grasp, config.rotation))
        run.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        run.optimizer.step()
        run.scheduler.step()
        step += 1
        run.global_step += 1
        b = depth.shape[0]
        seen += b
        seen_window += b
        loss_sum += float(loss.detach()) * b
        if step % config.log_every == 0 or step == run.steps:
            now = time.perf_counter()
            report(progress, min(epoch * run.steps + step, total_steps), total_steps, stage="step",
                   epoch=epoch + 1, step=step, steps=run.steps, loss=float(loss.detach()),
                   samples_per_s=seen_window / max(now - t_window, 1e-9))
            t_window, seen_window = now, 0
        if config.max_steps_per_epoch and step >= config.max_steps_per_epoch:
            break
    if seen == 0:
        raise InvalidInput("no training batch of at least 2 samples; use a smaller --batch-size")
    return {
        "epoch": float(epoch + 1),
        "train_loss": loss_sum / seen,
        "train_samples_per_s": seen / (time.perf_counter() - t0),
        "lr": float(run.scheduler.get_last_lr()[0]),
    }


def _save_epoch(run: _Run, epoch: int, metrics: dict[str, float]) -> None:
    """The end-of-epoch checkpoint (everything a resume needs), the CSV log and the updated record."""
    assert run.record is not None and run.label_mean is not None
    config, registry, model_id = run.config, run.registry, run.model_id
    ckpt = {
        "model": {k: v.detach().cpu() for k, v in run.net.state_dict().items()},
        "optimizer": _cpu(run.optimizer.state_dict()),
        "scheduler": run.scheduler.state_dict(),
        "epoch": epoch + 1,
        "global_step": run.global_step,
        "torch_rng": torch.get_rng_state(),
        "config": config.model_dump(mode="json"),
        "history": run.history,
        "label_mean": run.label_mean.tolist(),
        "datasets": run.record.datasets,
        "code_version": code_version(),
    }
    registry.save_torch(model_id, CHECKPOINT, ckpt)
    registry.write_bytes(model_id, LOG, _log_csv(run.history))
    run.record = run.record.model_copy(update={"metrics": metrics, "history": run.history,
                                               "epochs_done": epoch + 1,
                                               "config": config.model_dump(mode="json")})
    registry.save_record(run.record)


def _finish(run: _Run, metrics: dict[str, float], progress: Progress | None) -> TrainResult:
    """Save the final weights, mark the record complete, report ``done``."""
    assert run.record is not None
    run.registry.save_model(run.record, {k: v.detach().cpu() for k, v in run.net.state_dict().items()})
    record = run.record.model_copy(update={"status": "complete"})
    run.registry.save_record(record)
    epochs = run.config.epochs
    report(progress, epochs, epochs, stage="done", model_id=run.model_id, **metrics)
    return TrainResult(run.model_id, run.registry.root, record, metrics, run.history)


def _cpu(obj: Any) -> Any:
    if torch.is_tensor(obj):
        return obj.detach().cpu()
    if isinstance(obj, dict):
        return {k: _cpu(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return type(obj)(_cpu(v) for v in obj)
    return obj


def main(argv: list[str] | None = None) -> None:
    """``python -m training.train CONFIG.json``: run :func:`train` on a JSON config (used by tests)."""
    import json
    import sys

    from shared.progress import as_event

    args = sys.argv[1:] if argv is None else argv
    with open(args[0]) as fh:
        config = TrainConfig.build(**json.load(fh))
    def show(done: int, total: int, /, **info: Any) -> None:
        if info.get("stage") != "step":
            print(as_event(done, total, **info), flush=True)

    result = train(config, progress=show)
    print(result.model_id)


if __name__ == "__main__":
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    main()
