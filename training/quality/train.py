"""Training the grasp-quality network on labelled candidates (:mod:`training.quality.data`).

A candidate is shown either with its pose before AVPP or after it, at random, with the same label (AVPP
leaves an already collision-free pose where it is, so both are poses whose outcome after AVPP is the label).
Parallel jaws are symmetric: half the examples are turned by pi about the approach axis. Batches are whole
views (up to 64 candidates each), and the loss adds to the binary cross-entropy a listwise term that puts
each view's probability mass on its force-closure candidates. An epoch is one pass's worth of candidates.
The split is by object.
Metrics on the validation objects: log loss, AUC and ``top1_fc``, the force-closure rate of the best-scored
of each view's candidates (against ``random_fc``, a random candidate, and ``any_fc``, views with at least
one force-closure candidate).
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.nn import functional as F

from shared.errors import InvalidInput
from shared.inference.pipeline import network_camera
from shared.progress import Progress, report
from training.quality.net import CropConfig, QualityNet, flip_jaws, grasp_crops

QUALITY_MODEL = "quality.pt"
QUALITY_RECORD = "quality.json"


@dataclass(frozen=True)
class QualityTrainConfig:
    """Training settings (recorded with the model)."""

    data: tuple[str, ...]
    epochs: int = 6
    batch_size: int = 256
    lr: float = 1e-3
    weight_decay: float = 1e-5
    width: int = 16
    val_every_nth_object: int = 10
    listwise_weight: float = 0.5
    robust_weight: float = 0.0  # target = fc x (1 - w + w x robust label); 0: force closure alone
    init: str | None = None  # a quality.pt to start from (fine-tuning), or None for a new network
    threads: int = 2
    seed: int = 0
    crop: CropConfig = CropConfig()

    def to_dict(self) -> dict:
        d = asdict(self)
        d["data"] = [Path(p).name for p in self.data]
        d["init"] = None if self.init is None else Path(self.init).parent.name + "/" + Path(self.init).name
        return d


@dataclass
class QualityData:
    """Views (V, H, W) float32 m, ``view_object`` (V,), candidates: ``view`` (M,), ``pose`` (M, 4, 4),
    ``avpp_pose`` (M, 4, 4), ``fc`` (M,) bool, ``robust`` (M,) float32 (NaN where not labelled)."""

    depth: np.ndarray
    view_object: np.ndarray
    view: np.ndarray
    pose: np.ndarray
    avpp_pose: np.ndarray
    fc: np.ndarray
    hand: str
    objects: tuple[str, ...] = ()
    robust: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.float32))  # empty: all NaN

    def __post_init__(self) -> None:
        if len(self.robust) == 0:
            self.robust = np.full(len(self.fc), np.nan, dtype=np.float32)
        elif len(self.robust) != len(self.fc):
            raise ValueError(f"robust has {len(self.robust)} labels for {len(self.fc)} candidates")

    def subset(self, views: np.ndarray) -> QualityData:
        keep = np.isin(self.view, views)
        remap = np.full(len(self.depth), -1)
        remap[views] = np.arange(len(views))
        return QualityData(self.depth[views], self.view_object[views], remap[self.view[keep]],
                           self.pose[keep], self.avpp_pose[keep], self.fc[keep], self.hand, self.objects,
                           self.robust[keep])

    def target(self, robust_weight: float) -> np.ndarray:
        """(M,) float32 training target: ``fc`` scaled by ``1 - w + w x robust`` (unlabelled robust: 1)."""
        robust = np.nan_to_num(self.robust, nan=1.0)
        return (self.fc * (1.0 - robust_weight + robust_weight * robust)).astype(np.float32)


def load_quality_data(folders: list[str | Path]) -> QualityData:
    """Every complete part of the dataset folders, concatenated (objects renumbered per dataset)."""
    import zarr

    parts: dict[str, list[np.ndarray]] = {k: [] for k in ("depth", "view_object", "view", "pose", "avpp_pose",
                                                          "fc", "robust")}
    hands: set[str] = set()
    objects: set[str] = set()
    n_views, n_objects = 0, 0
    for folder in folders:
        for path in sorted(Path(folder).glob("part-*")):
            g = zarr.open_group(str(path), mode="r")
            attrs: dict[str, Any] = dict(g.attrs)
            if not attrs.get("complete"):
                continue
            hands.add(str(attrs["config"]["hand"]))
            objects.update(str(o) for o in attrs["summary"]["objects"])
            parts["depth"].append(_read(g, "depth").astype(np.float32) * np.float32(1e-4))
            parts["view_object"].append(_read(g, "view_object") + n_objects)
            parts["view"].append(_read(g, "cand_view") + n_views)
            parts["pose"].append(_read(g, "cand_pose"))
            parts["avpp_pose"].append(_read(g, "avpp_pose"))
            parts["fc"].append(_read(g, "fc"))
            parts["robust"].append(_read(g, "robust") if "robust" in g else
                                   np.full(len(parts["fc"][-1]), np.nan, dtype=np.float32))
            n_views += len(parts["depth"][-1])
        n_objects += 100_000
    if not parts["depth"] or len(hands) != 1:
        raise InvalidInput(f"quality data needs complete parts for one hand, found hands {sorted(hands)}")
    arrays = {k: np.concatenate(v) for k, v in parts.items()}
    return QualityData(**arrays, hand=hands.pop(), objects=tuple(sorted(objects)))


def _read(group: Any, key: str) -> np.ndarray:
    """The whole array ``key`` of a Zarr group as a numpy array."""
    return np.asarray(group[key][...])


def split_by_object(data: QualityData, every_nth: int) -> tuple[QualityData, QualityData]:
    """(train, validation): objects whose index is a multiple of ``every_nth`` validate."""
    val_views = np.nonzero(data.view_object % every_nth == 0)[0]
    train_views = np.nonzero(data.view_object % every_nth != 0)[0]
    return data.subset(train_views), data.subset(val_views)


def _intrinsics() -> tuple[float, float, float, float]:
    cam = network_camera(200)
    return cam.fx, cam.fy, cam.cx, cam.cy


def _batch_logits(net: QualityNet, data: QualityData, idx: np.ndarray, after_avpp: np.ndarray,
                  flip: np.ndarray) -> torch.Tensor:
    poses = np.where(after_avpp[:, None, None], data.avpp_pose[idx], data.pose[idx])
    P = torch.from_numpy(poses.astype(np.float32))
    P = torch.where(torch.from_numpy(flip)[:, None, None], flip_jaws(P), P)
    views, local = np.unique(data.view[idx], return_inverse=True)
    crops, feats = grasp_crops(torch.from_numpy(data.depth[views]), P, *_intrinsics(), crop=net.crop,
                               image_index=torch.from_numpy(local))
    return net(crops, feats)


def predict_scores(net: QualityNet, data: QualityData, batch: int = 2048) -> np.ndarray:
    """Logits (M,) of every candidate before AVPP (validation)."""
    net.eval()
    out = []
    with torch.inference_mode():
        for s in range(0, len(data.fc), batch):
            idx = np.arange(s, min(s + batch, len(data.fc)))
            zeros = np.zeros(len(idx), dtype=bool)
            out.append(_batch_logits(net, data, idx, zeros, zeros).numpy())
    return np.concatenate(out) if out else np.zeros(0)


def ranking_metrics(scores: np.ndarray, data: QualityData) -> dict[str, float]:
    """AUC, log loss and per-view top-1 / random / any force-closure rates."""
    y = data.fc.astype(float)
    order = np.argsort(scores)
    ranks = np.empty(len(scores))
    ranks[order] = np.arange(1, len(scores) + 1)
    pos = y.sum()
    auc = (ranks[y == 1].sum() - pos * (pos + 1) / 2) / max(pos * (len(y) - pos), 1)
    p = 1 / (1 + np.exp(-scores))
    logloss = float(-np.mean(y * np.log(p + 1e-7) + (1 - y) * np.log(1 - p + 1e-7)))
    top1, rnd, anyfc, top1_robust = [], [], [], []
    robust = data.target(1.0)
    for v in np.unique(data.view):
        m = data.view == v
        best = np.argmax(scores[m])
        top1.append(data.fc[m][best])
        top1_robust.append(robust[m][best])
        rnd.append(data.fc[m].mean())
        anyfc.append(data.fc[m].any())
    out = {"auc": float(auc), "logloss": logloss, "top1_fc": float(np.mean(top1)),
           "random_fc": float(np.mean(rnd)), "any_fc": float(np.mean(anyfc)), "views": len(top1)}
    if not np.isnan(data.robust[data.fc]).all():
        out["top1_robust"] = float(np.mean(top1_robust))  # fc x robust label of the best-scored candidate
    return out


def view_groups(data: QualityData) -> list[np.ndarray]:
    """Candidate indices of every view (list of (m_v,) int arrays)."""
    order = np.argsort(data.view, kind="stable")
    cuts = np.flatnonzero(np.diff(data.view[order])) + 1
    return np.split(order, cuts)


def _view_batch(groups: list[np.ndarray], size: int, rng: np.random.Generator, per_view: int = 64
                ) -> np.ndarray:
    """About ``size`` candidate indices: up to ``per_view`` from each of randomly chosen views."""
    out, total = [], 0
    while total < size:
        g = groups[int(rng.integers(len(groups)))]
        pick = g if len(g) <= per_view else rng.choice(g, per_view, replace=False)
        out.append(pick)
        total += len(pick)
    return np.concatenate(out)


def _loss(logits: torch.Tensor, target: np.ndarray, view: np.ndarray, listwise_weight: float) -> torch.Tensor:
    """Binary cross-entropy against ``target`` (M,) in [0, 1] plus ``listwise_weight`` x the mean, over
    views with a positive candidate, of -log of the view's softmax mass weighted by its targets over
    their maximum (with 0/1 targets: the softmax mass on the positive candidates)."""
    t = torch.from_numpy(target.astype(np.float32))
    loss = F.binary_cross_entropy_with_logits(logits, t)
    if listwise_weight <= 0:
        return loss
    terms = []
    for v in np.unique(view[target > 0]):
        m = torch.from_numpy(view == v)
        lv, tv = logits[m], t[m]
        pv = tv > 0
        w = tv[pv] / tv[pv].max()
        terms.append(torch.logsumexp(lv, 0) - torch.logsumexp(lv[pv] + torch.log(w), 0))
    return loss + listwise_weight * torch.stack(terms).mean() if terms else loss


def train_quality(config: QualityTrainConfig, out: Path, progress: Progress | None = None) -> dict:
    """Train, validate and write ``out/quality.pt`` + ``out/quality.json``; returns the record.

    ``progress`` (:mod:`shared.progress`; no stage): after each epoch, epochs done / ``config.epochs``, with
    the epoch's metrics as info (``epoch``, 1-based, ``train_loss``, the validation ranking metrics,
    ``seconds`` since the start; the record's ``history`` rows).
    """
    torch.manual_seed(config.seed)
    torch.set_num_threads(config.threads)
    rng = np.random.default_rng(config.seed)
    data = load_quality_data(list(config.data))
    train, val = split_by_object(data, config.val_every_nth_object)
    net = _initial_net(config)
    target = train.target(config.robust_weight)
    opt = torch.optim.AdamW(net.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    steps = config.epochs * max(len(train.fc) // config.batch_size, 1)  # one pass over the candidates
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, config.lr, total_steps=max(steps, 1))
    groups = view_groups(train)
    history, t0 = [], time.perf_counter()
    for epoch in range(config.epochs):
        net.train()
        losses = []
        for _ in range(steps // max(config.epochs, 1)):
            idx = _view_batch(groups, config.batch_size, rng)
            logits = _batch_logits(net, train, idx, rng.random(len(idx)) < 0.5, rng.random(len(idx)) < 0.5)
            loss = _loss(logits, target[idx], train.view[idx], config.listwise_weight)
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            losses.append(float(loss.detach()))
        metrics = {"epoch": epoch + 1, "train_loss": float(np.mean(losses)),
                   **ranking_metrics(predict_scores(net, val), val), "seconds": time.perf_counter() - t0}
        history.append(metrics)
        report(progress, epoch + 1, config.epochs, **metrics)
    base = _init_record(config)
    record = {"kind": "grasp-quality", "hand": data.hand, "config": config.to_dict(),
              "train_candidates": int(len(train.fc)), "val_candidates": int(len(val.fc)),
              "train_fc_rate": float(train.fc.mean()),
              "objects": sorted(set(data.objects) | set(base.get("objects", []))),
              "metrics": history[-1] if history else {},
              "history": history, "camera": network_camera(200).to_dict()}
    if config.init is not None:  # the lineage: what the starting weights were trained on
        record["init_record"] = {k: base[k] for k in ("config", "objects", "metrics", "init_record")
                                 if k in base}
    save_quality(net, record, Path(out))
    return record


def _init_record(config: QualityTrainConfig) -> dict:
    """The ``quality.json`` beside ``config.init`` ({} without one): its objects count as training objects
    of the fine-tuned model."""
    if config.init is None:
        return {}
    path = Path(config.init).parent / QUALITY_RECORD
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise InvalidInput(f"--init {Path(config.init).name} needs its {QUALITY_RECORD} beside it (the "
                           "objects it was trained on are recorded with the new model)") from exc
    return record if isinstance(record, dict) else {}


def _initial_net(config: QualityTrainConfig) -> QualityNet:
    """A new network, or with ``config.init`` the weights of that ``quality.pt`` (its crop and width must
    match the config's)."""
    if config.init is None:
        return QualityNet(config.crop, config.width)
    data = torch.load(Path(config.init), map_location="cpu", weights_only=True)
    if CropConfig(**data["crop"]) != config.crop or int(data["width"]) != config.width:
        raise InvalidInput(f"--init {Path(config.init).name}: crop {data['crop']} / width {data['width']} "
                           f"differ from the config's {config.crop.to_dict()} / {config.width}")
    net = QualityNet(config.crop, config.width)
    net.load_state_dict(data["state_dict"])
    return net


def save_quality(net: QualityNet, record: dict, out: Path) -> None:
    """Write the weights and the record atomically into ``out``; an existing ``quality.pt`` or
    ``quality.json`` there is replaced only when ``quality.json`` is a grasp-quality record (ours)."""
    _check_quality_folder(out)
    out.mkdir(parents=True, exist_ok=True)
    from shared.fileio import atomic_path, atomic_write_text

    with atomic_path(out / QUALITY_MODEL) as tmp:
        torch.save({"state_dict": net.state_dict(), "crop": net.crop.to_dict(), "width": net.width}, tmp)
    atomic_write_text(out / QUALITY_RECORD, json.dumps(record, indent=2))


def _check_quality_folder(out: Path) -> None:
    from shared.errors import InvalidInput

    record, weights = out / QUALITY_RECORD, out / QUALITY_MODEL
    if not record.exists() and not weights.exists():
        return
    try:
        ours = json.loads(record.read_text()).get("kind") == "grasp-quality"
    except (OSError, ValueError, AttributeError):
        ours = False
    if not ours:
        raise InvalidInput(f"{out.name!r} holds a {QUALITY_MODEL} or {QUALITY_RECORD} that is not a "
                           "grasp-quality model of ours; not overwritten, choose another folder")


def load_quality_record(folder: Path) -> dict:
    """The record ``quality.json`` in ``folder``."""
    return json.loads((Path(folder) / QUALITY_RECORD).read_text())


def load_quality(folder: Path) -> tuple[QualityNet, dict] | None:
    """The quality network and its record from ``folder``, or None when absent."""
    model, rec = Path(folder) / QUALITY_MODEL, Path(folder) / QUALITY_RECORD
    if not (model.is_file() and rec.is_file()):
        return None
    data = torch.load(model, map_location="cpu", weights_only=True)
    net = QualityNet(CropConfig(**data["crop"]), int(data["width"]))
    net.load_state_dict(data["state_dict"])
    return net.eval(), json.loads(rec.read_text())
