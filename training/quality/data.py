"""Labelled grasp candidates for the quality network, rendered from built-in objects.

Per view of an object (the evaluation's pose distribution, :func:`shared.rendering.views.render_view`): the
network input (segmented, Z-compensated, :func:`shared.inference.pipeline.prepare_network_input`), seeds
(the heuristic grasp, and with ``p_network_seed`` the regression network's grasp), ``candidates_per_view``
variations of a seed, either random cells of the inference grid (``candidates="grid"``, the distribution
the ranking sees, :func:`shared.policies.candidates.grid_params`) or random variations
(:func:`shared.policies.candidates.random_params`), and their labels from the full mesh
(:func:`shared.policies.labels.label_candidates`).

A dataset is a folder of Zarr v3 groups ``part-NNNN`` (one writer each), every one recording the config
that made it in its attributes::

    depth      (V, H, W) uint16   network input in 0.1 mm (shared.store.schema.encode_depth)
    view_object (V,)     int32    index into attrs["objects"]
    T_cam_obj  (V, 4, 4) float32  true object pose (network frame before Z-compensation)
    cand_view  (M,)      int32    the candidate's view
    cand_pose  (M, 4, 4) float32  candidate GCP pose, network frame (Z-compensated)
    avpp_pose  (M, 4, 4) float32  the same after AVPP on the network input
    valid      (M,)      bool     open hand free of the full mesh after AVPP
    fc         (M,)      bool     force closure after AVPP
    robust     (M,)      float32  with ``robust_n`` > 0: of ``robust_n`` displaced copies (10 mm / 5 degrees)
                                  of a force-closure candidate's pose after AVPP, the share that are force
                                  closure among the collision-free ones (the paper's average force closure);
                                  NaN for the other candidates and with ``robust_n`` = 0
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from shared.errors import InvalidInput
from shared.geometry.pose import pos_rpy_to_pose
from shared.home import apply_forwarded_env, forwarded_env
from shared.policies.candidates import (
    CandidateGrid,
    CandidateSampling,
    apply_params,
    grid_params,
    random_params,
)
from shared.policies.faces import FaceConfig, object_face_grasps
from shared.policies.heuristic import heuristic_pose
from shared.policies.labels import label_candidates
from shared.policies.ranking import ranked_part_grasps
from shared.progress import Progress, report


@dataclass(frozen=True)
class QualityDataConfig:
    """What a quality dataset part is made of (recorded in its attributes)."""

    objects: tuple[str, ...]
    views_per_object: int = 16
    candidates_per_view: int = 32
    hand: str = "panda"
    seed: int = 0
    p_network_seed: float = 0.25
    network: str = "pretrained"  # the regression model id whose grasps seed candidates
    sampling: CandidateSampling = field(default_factory=CandidateSampling)
    candidates: Literal["random", "grid"] = "grid"  # random variations, or cells of the inference grid
    grid: CandidateGrid = field(default_factory=CandidateGrid)
    robust_n: int = 0  # displaced copies per force-closure candidate for the ``robust`` label (0: none)
    # with ``source_parts`` > 0: per view also the policy's other grasp sources, every face grasp
    # (shared.policies.faces, with ``faces``) and that many of the best part grasps (shared.policies.slices)
    source_parts: int = 0
    faces: FaceConfig = field(default_factory=lambda: FaceConfig(thin_inward_m=0.01, reach_m=0.04,
                                                                 on_face=True))

    def to_dict(self) -> dict:
        d = asdict(self)
        d["objects"] = list(self.objects)
        return d


def _seed_poses(prepared, regression, rng: np.random.Generator, p_network: float, n: int) -> np.ndarray:
    """Seeds (n, 4, 4), one per candidate: the heuristic's grasp, or (with ``p_network``) the network's.
    Each is computed once per view; ``rng`` draws one choice per candidate."""
    use_network = np.array([regression is not None and rng.random() < p_network for _ in range(n)])
    heuristic = heuristic_pose(prepared.camera.backproject(prepared.network_input))
    if not use_network.any():
        return np.broadcast_to(heuristic, (n, 4, 4)).copy()
    network = pos_rpy_to_pose(np.asarray(regression.predict(prepared.network_input), dtype=float))
    return np.where(use_network[:, None, None], network, heuristic)


def label_view(obj, hand, depth: np.ndarray, T_cam_obj: np.ndarray, camera, regression,
               config: QualityDataConfig, rng: np.random.Generator, obj_co=None) -> dict:
    """One view's network input and labelled candidates (see the module doc for the fields)."""
    from shared.inference.pipeline import prepare_network_input

    prepared = prepare_network_input(depth, camera, None, True, 200)
    n = config.candidates_per_view
    seeds = _seed_poses(prepared, regression, rng, config.p_network_seed, n)
    if config.candidates == "grid":
        grid = grid_params(config.grid)
        params = grid[rng.choice(len(grid), size=n, replace=n > len(grid))]
    else:
        params = random_params(n, rng, config.sampling)
    cands = np.stack([apply_params(seeds[i], params[i:i + 1])[0] for i in range(n)])
    if config.source_parts > 0:
        cands = np.concatenate([cands, source_grasps(prepared.network_input, prepared.camera, config)])
    labels = label_candidates(obj, hand, T_cam_obj, prepared, cands, obj_co=obj_co)
    robust = robust_labels(obj, hand, T_cam_obj, prepared, labels, config.robust_n, rng)
    return {"network_input": prepared.network_input, "cand_pose": cands, "robust": robust, **labels}


def source_grasps(depth: np.ndarray, camera, config: QualityDataConfig) -> np.ndarray:
    """(k, 4, 4) GCP poses, network frame: every face grasp of ``depth`` (h, w) m and its
    ``config.source_parts`` best part grasps, the fallbacks the ranked policy may return instead of a
    ranked candidate (so that the network learns to judge them too)."""
    faces = object_face_grasps(depth, camera, config.faces).poses
    parts, _, _ = ranked_part_grasps(depth, camera, limit=config.source_parts)
    return np.concatenate([faces.reshape(-1, 4, 4), parts.reshape(-1, 4, 4)])


def robust_labels(obj, hand, T_cam_obj: np.ndarray, prepared, labels: dict, n: int,
                  rng: np.random.Generator) -> np.ndarray:
    """(M,) float32: for each force-closure candidate, the share of ``n`` displaced copies of its pose after
    AVPP that are force closure among the collision-free copies (the judge's average force closure,
    :func:`shared.grasping.robustness.robust_force_closure`); NaN elsewhere and when ``n`` is 0."""
    from shared.grasping.robustness import robust_force_closure
    from shared.policies.labels import network_to_object

    out = np.full(len(labels["force_closure"]), np.nan, dtype=np.float32)
    hits = np.flatnonzero(labels["force_closure"]) if n > 0 else np.zeros(0, dtype=int)
    if not len(hits):
        return out
    T_obj = network_to_object(prepared, T_cam_obj, labels["avpp_pose"][hits])
    for i, T in zip(hits, T_obj, strict=True):
        out[i] = robust_force_closure(obj, hand, T, n=n, rng=rng, quality=False).fraction_fc_of_valid
    return out


DATASET_FORMAT = "depthgrasp-quality-data-1"
_FIELDS = {"depth": np.uint16, "view_object": np.int32, "T_cam_obj": np.float32, "cand_view": np.int32,
           "cand_pose": np.float32, "avpp_pose": np.float32, "valid": bool, "fc": bool, "robust": np.float32}


def object_views(obj, object_index: int, hand, renderer, regression, config: QualityDataConfig,
                 rows: dict[str, list]) -> None:
    """Append ``config.views_per_object`` labelled views of ``obj`` to ``rows`` (lists per field).

    The views depend only on ``config.seed`` and ``object_index`` (their own random stream).
    """
    from shared.rendering.poses import PoseSamplerConfig
    from shared.rendering.views import render_view
    from shared.store.schema import encode_depth

    hull = np.asarray(obj.mesh.convex_hull.vertices, dtype=float)
    obj_co = obj.collision_object()
    rng = np.random.default_rng([config.seed, object_index])
    for _ in range(config.views_per_object):
        try:
            depth, T_cam_obj = render_view(obj, hull, renderer, PoseSamplerConfig(), rng)
            view = label_view(obj, hand, depth, T_cam_obj, renderer.camera, regression, config, rng, obj_co)
        except InvalidInput:
            continue
        v = len(rows["depth"])
        rows["depth"].append(encode_depth(view["network_input"]))
        rows["view_object"].append(object_index)
        rows["T_cam_obj"].append(T_cam_obj)
        rows["cand_view"].extend([v] * len(view["cand_pose"]))
        rows["cand_pose"].extend(view["cand_pose"])
        rows["avpp_pose"].extend(view["avpp_pose"])
        rows["valid"].extend(view["valid"])
        rows["fc"].extend(view["force_closure"])
        rows["robust"].extend(view["robust"])


def write_part(rows: dict[str, list], config: QualityDataConfig, path: Path, summary: dict) -> None:
    """Write one part (a Zarr v3 group, see the module doc) and mark it complete last."""
    import zarr

    _check_part_path(path)
    group = zarr.open_group(str(path), mode="w")
    for key, dtype in _FIELDS.items():
        group.create_array(key, data=np.asarray(rows[key], dtype=dtype))
    group.attrs.update({"config": config.to_dict(), "summary": summary, "complete": True})


def generate_part(config: QualityDataConfig, part: int, object_ids: list[str], out: Path) -> dict:
    """Render and label every view of catalogue objects ``object_ids`` into ``out/part-{part:04d}``."""
    from shared.geometry.camera import CameraIntrinsics
    from shared.hands import load_hand
    from shared.objects.catalogue import Catalogue
    from shared.rendering import get_renderer

    t0 = time.perf_counter()
    catalogue, hand = Catalogue(), load_hand(config.hand)
    renderer = get_renderer("pybullet", CameraIntrinsics())
    regression = _regression(config)
    rows: dict[str, list] = {k: [] for k in _FIELDS}
    for oid in object_ids:
        object_views(catalogue.load(oid), config.objects.index(oid), hand, renderer, regression, config, rows)
    summary = {"part": part, "objects": object_ids, "views": len(rows["depth"]),
               "candidates": len(rows["fc"]), "fc_rate": float(np.mean(rows["fc"])) if rows["fc"] else 0.0,
               "seconds": time.perf_counter() - t0}
    write_part(rows, config, out / f"part-{part:04d}", summary)
    return summary


def _regression(config: QualityDataConfig):
    if config.p_network_seed <= 0:
        return None
    import torch

    from training.predictor import load_predictor

    torch.set_num_threads(1)
    return load_predictor(config.network)


def generate_dataset(config: QualityDataConfig, out: Path, workers: int = 1, objects_per_part: int = 8,
                     progress: Progress | None = None) -> list[dict]:
    """All parts of a dataset under ``out`` (existing complete parts are kept), ``workers`` processes;
    returns the summaries of the parts written now, in the order they completed.

    ``progress`` (:mod:`shared.progress`; no stage): after each part, parts complete / parts of the dataset
    (those kept from an earlier run counted), with the part's summary as info (``part``, ``objects``,
    ``views``, ``candidates``, ``fc_rate``, ``seconds``).
    """
    import multiprocessing as mp

    check_training_objects(config.objects)
    out = Path(out)
    _check_output(out, config)
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps({"format": DATASET_FORMAT, **config.to_dict()}, indent=2))
    ids = list(config.objects)
    parts = [(i, ids[s:s + objects_per_part]) for i, s in enumerate(range(0, len(ids), objects_per_part))]
    jobs = [(config, i, part_ids, out) for i, part_ids in parts if not _complete(out / f"part-{i:04d}")]
    results: list[dict] = []
    done = len(parts) - len(jobs)
    # forkserver children do not inherit this process's settings (a forkserver started earlier under
    # another DEPTHGRASP_HOME would read the wrong catalogue): hand them over, as shared.generation.local
    with mp.get_context("forkserver").Pool(workers, initializer=apply_forwarded_env,
                                           initargs=(forwarded_env(),)) as pool:
        for summary in pool.imap_unordered(_run_part, jobs):
            results.append(summary)
            report(progress, done + len(results), len(parts), **summary)
    return results


def check_training_objects(object_ids: tuple[str, ...]) -> None:
    """Refuse objects outside the catalogue's ``train`` split (evaluation objects never train)."""
    from shared.objects.catalogue import Catalogue

    catalogue = Catalogue()
    bad = [oid for oid in object_ids if catalogue.get(oid).split != "train"]
    if bad:
        raise InvalidInput(f"quality data is made from training objects only; not in the train split: "
                           f"{', '.join(bad[:5])}{' ...' if len(bad) > 5 else ''}")


def _check_output(out: Path, config: QualityDataConfig) -> None:
    """Refuse an output folder that is neither new, nor empty, nor a quality dataset made with ``config``
    (resuming it with another config would mix two datasets); nothing is deleted or overwritten."""
    if not out.exists():
        return
    if not out.is_dir():
        raise InvalidInput(f"the quality data output {out.name!r} is a file, not a folder")
    if not any(out.iterdir()):
        return
    path = out / "config.json"
    try:
        recorded = json.loads(path.read_text())
    except (OSError, ValueError):
        recorded = None
    if not isinstance(recorded, dict):
        raise InvalidInput(f"the quality data output {out.name!r} holds other files and no quality dataset; "
                           "choose a new or empty folder")
    recorded.pop("format", None)
    if json.loads(json.dumps(config.to_dict())) != recorded:
        raise InvalidInput(f"{out.name!r} holds a quality dataset made with another config; choose a new "
                           "folder (or repeat the same command to complete it)")


def _check_part_path(path: Path) -> None:
    """A part is written only where nothing is, or over an earlier, incomplete part (a Zarr group)."""
    if path.exists() and not (path / "zarr.json").is_file():
        raise InvalidInput(f"{path.name!r} exists and is not a part of this quality dataset; not overwritten")


def _run_part(job) -> dict:
    return generate_part(*job)


def _complete(path: Path) -> bool:
    attrs = path / "zarr.json"
    return attrs.is_file() and bool(json.loads(attrs.read_text()).get("attributes", {}).get("complete"))
