"""The default grasp policy: the regression network and the heuristic propose, the quality network ranks.

:func:`load_ranked_predictor` builds a :class:`shared.policies.ranking.RankedPolicy` from a folder holding a
quality network (``quality.pt`` + ``quality.json``) and a regression predictor (its seeder). The result is a
predictor like any model: a :class:`shared.inference.predictor.Predictor` (``model_id``, ``camera`` (the
quality record's), ``hand`` (a Hand), ``predict``).
"""

from __future__ import annotations

import concurrent.futures
import os
import threading
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from shared.errors import InvalidInput
from shared.geometry.camera import CameraIntrinsics
from shared.home import usable_cores
from shared.inference.pipeline import network_camera
from shared.policies.antipodal import SilhouetteConfig, SilhouetteScorer
from shared.policies.candidates import CandidateGrid
from shared.policies.faces import FaceConfig
from shared.policies.ranking import RankedPolicy, RankingConfig, Scorer, WeightedScorer
from shared.policies.slices import SliceConfig
from training.heap import retain_freed_memory
from training.quality.net import QualityNet, flip_jaws, grasp_crops
from training.quality.train import load_quality


class TorchScorer:
    """:class:`shared.policies.ranking.Scorer` with a :class:`QualityNet` (CPU, thread-safe); with
    ``symmetric`` the logit is averaged over the grasp and its jaw-swapped twin (the same parallel grasp).

    Where the network's conv features are row-independent (:meth:`QualityNet.rows_independent`, the
    oneDNN path), a bound scorer keeps each pose's crop features and conv output for the request, so a
    pose scored again (the re-score after AVPP of a candidate AVPP did not move) is not convolved twice,
    and splits the crops and convolutions of a large batch over up to ``threads`` threads (default:
    :func:`default_conv_threads`), no more than there are idle cores (:func:`idle_cores`). The head
    always runs on the whole batch asked for: the logits are the same, bit for bit, as
    :meth:`QualityNet.score` on that batch."""

    def __init__(self, net: QualityNet, camera, symmetric: bool = False, threads: int | None = None):
        self.net = net.eval()
        self.symmetric = symmetric
        self.intrinsics: tuple[float, float, float, float] = (camera.fx, camera.fy, camera.cx, camera.cy)
        self.threads = default_conv_threads() if threads is None else max(1, int(threads))
        self._lock = threading.Lock()

    def score(self, depth: np.ndarray, poses: np.ndarray) -> np.ndarray:
        return self.bind(depth)(poses)

    def bind(self, depth: np.ndarray):
        """``poses (N, 4, 4) -> logits (N,)`` on ``depth`` (H, W) m, the image converted once and each
        pose's features computed once."""
        d = torch.from_numpy(np.ascontiguousarray(depth, dtype=np.float32))
        memo = _FeatureMemo()
        return lambda poses: self._score(d, poses, memo)

    def _score(self, d: torch.Tensor, poses: np.ndarray, memo: _FeatureMemo) -> np.ndarray:
        P = torch.from_numpy(np.asarray(poses, dtype=np.float32))
        if not len(P):
            return np.zeros(0, dtype=np.float32)
        with self._lock, torch.inference_mode():
            if not self.symmetric:
                return self._logits(d, P, memo).numpy()
            both = self._logits(d, torch.cat([P, flip_jaws(P)]), memo)
            return (0.5 * (both[: len(P)] + both[len(P):])).numpy()

    def _logits(self, d: torch.Tensor, P: torch.Tensor, memo: _FeatureMemo) -> torch.Tensor:
        """Logits (N,) of float32 poses ``P`` (N, 4, 4): :meth:`QualityNet.score`'s, the features of poses
        not in ``memo`` computed and added to it."""
        if len(P) < 2 or not self.net.rows_independent():
            return self.net.score(d, P, self.intrinsics)
        rows, new = memo.rows(P)
        if len(new):
            memo.add(*self._features(d, P[new]))
        x, feats = memo.get(rows)
        return self.net.head_logits(x, feats)

    def _features(self, d: torch.Tensor, P: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Conv features (n, cells) and grasp features (n, 7) of poses ``P`` (n, 4, 4), the crops and
        convolutions of a large batch split over up to ``self.threads`` threads (row-independent: the
        same values as one batch)."""
        parts = min(self.threads, len(P) // _MIN_ROWS_PER_THREAD)
        if parts > 1:
            parts = min(parts, 1 + idle_cores())
        if parts < 2:
            return _crop_features(self.net, d, P, self.intrinsics)
        chunks = torch.tensor_split(P, parts)
        others = [_helper_pool().submit(_crop_features, self.net, d, c, self.intrinsics) for c in chunks[1:]]
        done = [_crop_features(self.net, d, chunks[0], self.intrinsics)] + [f.result() for f in others]
        return torch.cat([x for x, _ in done]), torch.cat([f for _, f in done])


class _FeatureMemo:
    """The conv features (M, cells) and grasp features (M, 7) of the poses a bound scorer has seen, and
    each pose's row, keyed by its float32 bytes (equal bytes: equal crops and features)."""

    def __init__(self) -> None:
        self.index: dict[bytes, int] = {}
        self.x: torch.Tensor | None = None
        self.feats: torch.Tensor | None = None

    def rows(self, P: torch.Tensor) -> tuple[list[int], torch.Tensor]:
        """The memo row (N,) of each pose of ``P`` (N, 4, 4) once the poses ``P[new]`` (the first of
        each pose not seen yet) are added, in order, by :meth:`add`; and ``new``."""
        raw, size = P.numpy().tobytes(), 16 * P.element_size()
        rows: list[int] = []
        new: list[int] = []
        count = len(self.index)
        for i in range(len(P)):
            key = raw[i * size:(i + 1) * size]
            row = self.index.get(key)
            if row is None:
                row = self.index[key] = count + len(new)
                new.append(i)
            rows.append(row)
        return rows, torch.tensor(new, dtype=torch.long)

    def add(self, x: torch.Tensor, feats: torch.Tensor) -> None:
        self.x = x if self.x is None else torch.cat([self.x, x])
        self.feats = feats if self.feats is None else torch.cat([self.feats, feats])

    def get(self, rows: list[int]) -> tuple[torch.Tensor, torch.Tensor]:
        assert self.x is not None and self.feats is not None
        if rows == list(range(len(self.x))):  # every pose new, in order: the features as computed
            return self.x, self.feats
        index = torch.tensor(rows, dtype=torch.long)
        return self.x[index], self.feats[index]


#: the fewest poses worth a second thread (a 16-crop convolution takes about 1 ms on one core)
_MIN_ROWS_PER_THREAD = 16
_MAX_HELPERS = 15  # threads are started only as needed
_POOL: concurrent.futures.ThreadPoolExecutor | None = None
_POOL_LOCK = threading.Lock()


#: environment variable: threads for the quality network's convolutions (an integer >= 1)
THREADS_ENV = "DEPTHGRASP_QUALITY_THREADS"


def default_conv_threads() -> int:
    """``$DEPTHGRASP_QUALITY_THREADS`` when set, else 2 where this process may run on 2 or more cores,
    else 1. Only the speed depends on it: the logits are the same on any number of threads."""
    raw = os.environ.get(THREADS_ENV, "").strip()
    if raw:
        if not raw.isdigit() or int(raw) < 1:
            raise InvalidInput(f"{THREADS_ENV} must be an integer >= 1, got {raw!r}")
        return int(raw)
    return 2 if usable_cores() >= 2 else 1


def idle_cores() -> int:
    """Cores of this process's affinity that nothing is running on now: the cores less the runnable
    tasks (``/proc/loadavg``'s fourth field, this thread included). On a shared machine the helper
    threads only help when a core is idle; a busy core would make the request wait for it. A large
    number where this cannot be read (not Linux): the thread count alone decides."""
    try:
        runnable = int(Path("/proc/loadavg").read_text().split()[3].split("/")[0])
    except (OSError, ValueError, IndexError):
        return 1 << 10
    return max(0, usable_cores() - runnable)


def _helper_pool() -> concurrent.futures.ThreadPoolExecutor:
    """The helper threads that take the other parts of a large batch's convolutions."""
    global _POOL
    with _POOL_LOCK:
        if _POOL is None:
            _POOL = concurrent.futures.ThreadPoolExecutor(_MAX_HELPERS, thread_name_prefix="quality-conv")
        return _POOL


def _forget_pool_after_fork() -> None:
    """A forked child has no helper thread (only its parent's record of one): it starts its own."""
    global _POOL, _POOL_LOCK
    _POOL, _POOL_LOCK = None, threading.Lock()


os.register_at_fork(after_in_child=_forget_pool_after_fork)


def _crop_features(net: QualityNet, d: torch.Tensor, P: torch.Tensor,
                   intrinsics: tuple[float, float, float, float]) -> tuple[torch.Tensor, torch.Tensor]:
    """``(QualityNet.features(crops), feats)`` of poses ``P`` (n >= 1, 4, 4) on ``d`` (H, W), without
    autograd (in whatever thread runs it); a single pose is convolved as a batch of two copies, the
    oneDNN path (:meth:`QualityNet.rows_independent`)."""
    with torch.inference_mode():
        crops, feats = grasp_crops(d, P, *intrinsics, crop=net.crop)
        if len(P) == 1:
            return net.features(crops.expand(2, -1, -1, -1).contiguous())[:1], feats
        return net.features(crops), feats


@dataclass(frozen=True)
class PolicyRecord:
    """What the pipeline reads of a model record (``id``, ``config["hand"]``, ``datasets``)."""

    id: str
    config: dict
    datasets: list


@dataclass(frozen=True)
class PolicySpec:
    """How the bundled policy ranks (recorded as ``policy`` in ``quality.json``): the score is
    ``network_weight`` x the quality network's logit + ``silhouette_weight`` x the silhouette antipodal
    margin (degrees, :mod:`shared.policies.antipodal`; in slice mode with ``slice_tip_m``);
    ``network_seed``: the regression network's grasp seeds candidates too; as in :class:`RankingConfig`:
    ``depths_m``, ``tilts_deg``, ``top_k``, ``face_below`` (the score under which a fallback is returned
    instead; ``part_below`` that score for the part grasp), ``fallbacks`` (the face grasp of
    :mod:`shared.policies.faces`, the part grasp of :mod:`shared.policies.slices`, tried in order),
    ``robust_copies`` (the choice after AVPP by the share of displaced copies that still score at least
    ``face_below``) and ``part_candidates`` (part grasps in the ranking); ``face_balance_margin``: the face
    grasp's ``FaceConfig.balance_margin``, ``face_max_extent_m`` its ``max_extent_m``,
    ``face_thin_inward_m`` its ``thin_inward_m``, ``face_reach_m`` its ``reach_m``, ``face_on_face`` its
    ``on_face``, ``face_plane_fit`` its ``plane_fit``, ``face_plane_max_rms_m`` its
    ``plane_max_rms_m`` and ``face_flat_radius_m`` its ``flat_radius_m``;
    ``part_robust_copies``, ``part_top_k`` and ``flat_face_below`` as in :class:`RankingConfig`;
    ``part_contact_offset_m``: the part grasps' ``SliceConfig.contact_offset_m``; ``source_choice``,
    ``source_bias``, ``source_parts_below`` and ``source_walls_below`` as in :class:`RankingConfig`, the
    judge being the quality network alone; ``wall_depths_m``: the wall grasps' GCP depths
    (``SliceConfig.wall_gcp_depths_m``; None: the part grasps'); ``strip_depth_m``,
    ``strip_max_width_m`` and ``strip_curved_max_width_m``: the strip grasps' ``FaceConfig`` options (the
    ``"strips"`` fallback),
    ``strip_options`` as in :class:`RankingConfig`."""

    network_weight: float = 1.0
    silhouette_weight: float = 0.0
    network_seed: bool = False
    depths_m: tuple[float, ...] = (-0.005, 0.005, 0.015, 0.025)
    tilts_deg: tuple[float, ...] = (20.0,)
    top_k: int = 6
    face_below: float | None = None
    fallbacks: tuple[str, ...] = ("faces",)
    robust_copies: int = 0
    slice_tip_m: float | None = None
    part_candidates: int = 0
    part_below: float | None = None
    face_balance_margin: float | None = None
    part_robust_copies: int = 0
    face_max_extent_m: float = FaceConfig.max_extent_m
    part_contact_offset_m: float = SliceConfig.contact_offset_m
    part_top_k: int = 6
    flat_face_below: float | None = None
    face_thin_inward_m: float | None = None
    face_reach_m: float = FaceConfig.reach_m
    face_on_face: bool = False
    face_plane_fit: bool = False
    face_plane_max_rms_m: float | None = None
    face_flat_radius_m: float | None = None
    source_choice: bool = False
    source_bias: tuple[tuple[str, float], ...] = ()
    source_parts_below: float | None = None
    source_walls_below: float | None = None
    wall_depths_m: tuple[float, ...] | None = None
    strip_depth_m: float = FaceConfig.strip_depth_m
    strip_max_width_m: float = FaceConfig.strip_max_width_m
    strip_curved_max_width_m: float | None = None
    strip_options: int = 1

    @classmethod
    def from_record(cls, record: dict) -> PolicySpec:
        raw = dict(record.get("policy") or {})
        for key in ("depths_m", "tilts_deg", "fallbacks", "wall_depths_m"):
            if raw.get(key) is not None:
                raw[key] = tuple(raw[key])
        if "source_bias" in raw:  # recorded as {fallback: offset} or as pairs
            bias = raw["source_bias"]
            pairs = bias.items() if isinstance(bias, dict) else bias
            raw["source_bias"] = tuple((str(k), float(v)) for k, v in pairs)
        return cls(**raw)

    def ranking(self) -> RankingConfig:
        return RankingConfig(grid=CandidateGrid(depths_m=self.depths_m, tilts_deg=self.tilts_deg),
                             top_k=self.top_k, face_below=self.face_below, fallbacks=self.fallbacks,
                             robust_copies=self.robust_copies, part_candidates=self.part_candidates,
                             part_below=self.part_below,
                             faces=FaceConfig(balance_margin=self.face_balance_margin,
                                              max_extent_m=self.face_max_extent_m,
                                              thin_inward_m=self.face_thin_inward_m,
                                              reach_m=self.face_reach_m, on_face=self.face_on_face,
                                              plane_fit=self.face_plane_fit,
                                              plane_max_rms_m=self.face_plane_max_rms_m,
                                              flat_radius_m=self.face_flat_radius_m,
                                              strip_depth_m=self.strip_depth_m,
                                              strip_max_width_m=self.strip_max_width_m,
                                              strip_curved_max_width_m=self.strip_curved_max_width_m),
                             part_robust_copies=self.part_robust_copies,
                             parts=SliceConfig(contact_offset_m=self.part_contact_offset_m,
                                               wall_gcp_depths_m=self.wall_depths_m),
                             part_top_k=self.part_top_k, flat_face_below=self.flat_face_below,
                             source_choice=self.source_choice, source_bias=self.source_bias,
                             source_parts_below=self.source_parts_below,
                             source_walls_below=self.source_walls_below,
                             strip_options=self.strip_options)


def build_scorer(net: QualityNet, camera, spec: PolicySpec, symmetric: bool = False):
    """The scorer ``spec`` describes (the network, the silhouette score, or their weighted sum)."""
    # the cheap silhouette score first: the network then scores only what it left finite
    parts: list[tuple[Scorer, float]] = []
    if spec.silhouette_weight:
        config = SilhouetteConfig(slice_tip_m=spec.slice_tip_m)
        parts.append((SilhouetteScorer(camera, config), spec.silhouette_weight))
    if spec.network_weight:
        parts.append((TorchScorer(net, camera, symmetric), spec.network_weight))
    if not parts:
        raise ValueError("a policy needs a non-zero network or silhouette weight")
    if len(parts) == 1 and parts[0][1] == 1.0:
        return parts[0][0]
    return WeightedScorer(tuple(p[0] for p in parts), tuple(p[1] for p in parts))


def load_ranked_predictor(folder: Path, seeder, hand_name: str | None = None,
                          spec: PolicySpec | None = None, symmetric: bool = False) -> RankedPolicy | None:
    """The ranked policy of the quality network in ``folder`` (None if absent), ranked as ``spec`` (default:
    the record's ``policy``), seeded by the heuristic and ``seeder`` (when given)."""
    from shared.hands import load_hand

    loaded = load_quality(folder)
    if loaded is None:
        return None
    retain_freed_memory()  # a request's crops and activations stay in the heap (training/heap.py)
    net, record = loaded
    spec = spec or PolicySpec.from_record(record)
    recorded = record.get("camera")
    camera = CameraIntrinsics(**recorded) if isinstance(recorded, dict) else network_camera(200)
    hand = load_hand(hand_name or record["hand"])
    seeders = () if seeder is None else (seeder,)
    model_id = "ranked" if seeder is None else f"ranked:{seeder.model_id}"
    policy_record = PolicyRecord(model_id, {"hand": hand.name, "policy": asdict(spec)},
                                 [{"quality": record.get("config", {}).get("data", [])}])
    scorer = build_scorer(net, camera, spec, symmetric)
    judge = next((p for p in getattr(scorer, "scorers", (scorer,)) if isinstance(p, TorchScorer)), scorer)
    policy = RankedPolicy(scorer, hand, camera, seeders, spec.ranking(), model_id=model_id,
                          record=policy_record, judge=judge)
    policy.quality_record = record
    return policy
