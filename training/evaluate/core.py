"""The paper's Table I on unseen objects: render, infer, AVPP, then judge against the full object model.

For each object, ``samples_per_object`` random poses are drawn (the training pose distribution), a depth
image is rendered, and the grasp pipeline (:func:`shared.inference.pipeline.grasp_from_depth`: Z-Compensation,
the network, AVPP) returns a grasp in the camera frame. It is moved into the object frame with the known
pose (never shown to the network) and scored with the analytic tools:

* **valid**: the open hand is collision-free with the full object mesh after AVPP (an invalid grasp counts
  as not force closure, quality 0, as in the paper);
* **force closure** of the grasp itself after closing the hand;
* **average force closure** (the paper's column): of ``robust_n`` displaced copies (10 mm / 5 degrees,
  :func:`shared.grasping.robustness.robust_force_closure`), the share that are force closure among the
  collision-free copies (Simox's pose-uncertainty evaluation); **strict** counts copies in collision as
  failures;
* **quality**: epsilon normalised by the object wrench space (the paper's scale; 0 unless FC);
* **AVPP necessary**: AVPP shifted the hand;
* **failure**: ``fc``, ``collision`` (open hand hits the mesh), ``no_contact`` (no finger touches),
  ``one_side`` (a single finger touches), ``not_fc`` (several fingers touch, not force closure) or
  ``error`` (the pipeline rejected the view or the network's output).

Paired views: the views of an object come from ``default_rng([seed, stable_hash(object_id)])``, used only for
:func:`shared.rendering.views.render_view`; the displaced copies of view ``j`` come from
``default_rng([seed, stable_hash(object_id), j])``, fresh for every method. So every method is judged on the
same depth images and the same copy noise, whatever any method did.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from shared.errors import InvalidInput
from shared.geometry.camera import CameraIntrinsics
from shared.geometry.pose import invert
from shared.grasping.evaluate import evaluate_grasp
from shared.grasping.robustness import robust_force_closure
from shared.inference.pipeline import GraspOptions, grasp_from_depth
from shared.rendering import get_renderer
from shared.rendering.poses import PoseSamplerConfig
from shared.rendering.views import render_view

FAILURES = ("collision", "no_contact", "one_side", "not_fc", "error")


@dataclass(frozen=True)
class HarnessConfig:
    """What is evaluated per object: views, displaced copies, seed, pose distribution, renderer.

    ``keep_views``: how many of the first views (depth + pose) are returned for the report's strip.
    """

    samples_per_object: int = 256
    robust_n: int = 300
    seed: int = 0
    pose: PoseSamplerConfig = field(default_factory=PoseSamplerConfig)
    renderer: str = "pybullet"
    keep_views: int = 0

    def __post_init__(self) -> None:
        if self.samples_per_object <= 0:
            raise InvalidInput(f"samples_per_object must be positive, got {self.samples_per_object}")
        if self.robust_n < 0:
            raise InvalidInput(f"robust_n must be >= 0, got {self.robust_n}")


def stable_hash(text: str) -> int:
    """A 64-bit non-negative integer of ``text`` that is the same in every process and Python version."""
    return int.from_bytes(hashlib.sha1(str(text).encode()).digest()[:8], "little")


def view_rng(seed: int, object_id: str) -> np.random.Generator:
    """The stream that draws the views (poses) of one object, and nothing else."""
    return np.random.default_rng([int(seed), stable_hash(object_id)])


def copy_rng(seed: int, object_id: str, view: int) -> np.random.Generator:
    """The stream of the displaced copies of view ``view`` (a fresh one per method)."""
    return np.random.default_rng([int(seed), stable_hash(object_id), int(view)])


@dataclass(frozen=True)
class SampleOutcome:
    """One evaluated view of one object by one method (fractions in [0, 1], quality normalised).

    ``robust_fc``: FC copies / collision-free copies (the paper's average FC); ``robust_fc_strict``: FC
    copies / all copies; ``robust_valid``: collision-free copies / all copies. Poses (4, 4), metres, camera
    optical frame: ``T_cam_obj`` the object, ``T_cam_gcp`` the returned grasp (after AVPP),
    ``T_cam_gcp_network`` before AVPP (NaN on ``error``). ``fingers_touching``: fingers with a contact.
    ``seconds``: inference plus judging wall time (an oracle's ``observe``, which plans, is not counted).
    """

    object_id: str
    valid: bool
    force_closure: bool
    robust_fc: float
    quality: float
    avpp_applied: bool
    avpp_shift_m: float
    view: int = 0
    method: str = ""
    robust_fc_strict: float = 0.0
    robust_valid: float = 0.0
    failure: str = "error"
    fingers_touching: int = 0
    T_cam_obj: np.ndarray = field(default_factory=lambda: np.full((4, 4), np.nan), compare=False)
    T_cam_gcp: np.ndarray = field(default_factory=lambda: np.full((4, 4), np.nan), compare=False)
    T_cam_gcp_network: np.ndarray = field(default_factory=lambda: np.full((4, 4), np.nan), compare=False)
    seconds: float = 0.0
    error: str = ""


def fingers_touching(hand, contacts) -> int:
    """How many of ``hand``'s fingers have at least one of ``contacts`` (by contact link)."""
    finger_of = {c: f.name for f in hand.fingers for c in f.contact_links}
    return len({finger_of[link] for link in contacts.links if link in finger_of})


def classify(valid: bool, force_closure: bool, touching: int) -> str:
    """The failure category of one grasp (``fc`` when it holds), see the module doc."""
    if not valid:
        return "collision"
    if force_closure:
        return "fc"
    if touching == 0:
        return "no_contact"
    return "one_side" if touching == 1 else "not_fc"


def robust_fractions(obj, hand, T_obj_gcp, n: int, rng: np.random.Generator) -> tuple[float, float, float]:
    """``(fc / collision-free, fc / all, collision-free / all)`` of ``n`` displaced copies of
    ``T_obj_gcp``."""
    res = robust_force_closure(obj, hand, T_obj_gcp, n=n, rng=rng, quality=False)
    of_valid = getattr(res, "fraction_fc_of_valid", None)
    if of_valid is None:
        of_valid = res.fraction_fc / res.fraction_valid if res.fraction_valid > 0 else 0.0
    return float(of_valid), float(res.fraction_fc), float(res.fraction_valid)


def evaluate_sample(obj, hand, predictor, depth, T_cam_obj, camera: CameraIntrinsics, robust_n: int,
                    rng: np.random.Generator, view: int = 0, method: str | None = None) -> SampleOutcome:
    """Infer on ``depth`` (H, W) metres and judge the grasp on the full model of ``obj`` posed at
    ``T_cam_obj`` (4, 4); ``rng`` draws the displaced copies only."""
    method = method or str(getattr(predictor, "model_id", "model"))
    observe = getattr(predictor, "observe", None)
    options = GraspOptions(fx=camera.fx, fy=camera.fy, cx=camera.cx, cy=camera.cy, hand=hand.name)
    t0 = time.perf_counter()
    try:
        if observe is not None:  # evaluation-only predictors (the oracle) see the true pose; not timed
            observe(obj, np.asarray(T_cam_obj, dtype=float), depth, camera)
            t0 = time.perf_counter()
        result = grasp_from_depth(depth, options, predictor, hand)
    except InvalidInput as exc:
        return SampleOutcome(obj.id, False, False, 0.0, 0.0, False, 0.0, view, method,
                             T_cam_obj=np.asarray(T_cam_obj, dtype=float), seconds=time.perf_counter() - t0,
                             error=str(exc))
    T_obj_gcp = invert(T_cam_obj) @ result.T_cam_gcp
    ev = evaluate_grasp(obj, hand, T_obj_gcp)
    fc = bool(ev.valid and ev.force_closure)
    robust = (0.0, 0.0, 0.0)
    if ev.valid and robust_n > 0:
        robust = robust_fractions(obj, hand, T_obj_gcp, robust_n, rng)
    touching = fingers_touching(hand, ev.contacts) if ev.valid else 0
    return SampleOutcome(
        object_id=obj.id,
        valid=bool(ev.valid),
        force_closure=fc,
        robust_fc=robust[0],
        quality=float(ev.quality_normalized) if fc else 0.0,
        avpp_applied=bool(result.avpp.applied),
        avpp_shift_m=float(result.avpp.shift_m),
        view=int(view),
        method=method,
        robust_fc_strict=robust[1],
        robust_valid=robust[2],
        failure=classify(bool(ev.valid), fc, touching),
        fingers_touching=touching,
        T_cam_obj=np.asarray(T_cam_obj, dtype=float),
        T_cam_gcp=np.asarray(result.T_cam_gcp, dtype=float),
        T_cam_gcp_network=np.asarray(result.T_cam_gcp_network, dtype=float),
        seconds=time.perf_counter() - t0,
    )


@dataclass(frozen=True)
class ObjectResult:
    """All methods on one object's views: ``outcomes[method]`` (samples,), the first ``keep_views`` views
    as ``views`` [(depth (H, W) float32 m, T_cam_obj (4, 4))], and the render time (s)."""

    object_id: str
    name: str
    outcomes: dict[str, list[SampleOutcome]]
    views: list[tuple[np.ndarray, np.ndarray]]
    render_seconds: float

    @property
    def id(self) -> str:
        return self.object_id


def evaluate_object(obj, hand, predictors: dict, config: HarnessConfig, renderer=None,
                    progress=None) -> ObjectResult:
    """Render ``config.samples_per_object`` paired views of ``obj`` once and judge every predictor on each.

    ``predictors``: method name -> predictor. ``progress(view_index)`` is called after each view.
    """
    camera = CameraIntrinsics()
    render = renderer or get_renderer(config.renderer, camera)
    hull = np.asarray(obj.mesh.convex_hull.vertices, dtype=float)
    views_rng = view_rng(config.seed, obj.id)
    outcomes: dict[str, list[SampleOutcome]] = {m: [] for m in predictors}
    kept, render_s = [], 0.0
    for j in range(config.samples_per_object):
        t0 = time.perf_counter()
        depth, T_cam_obj = render_view(obj, hull, render, config.pose, views_rng)
        render_s += time.perf_counter() - t0
        if j < config.keep_views:
            kept.append((depth, T_cam_obj))
        for method, predictor in predictors.items():
            rng = copy_rng(config.seed, obj.id, j)
            outcomes[method].append(evaluate_sample(obj, hand, predictor, depth, T_cam_obj, render.camera,
                                                    config.robust_n, rng, view=j, method=method))
        if progress is not None:
            progress(j)
    return ObjectResult(obj.id, obj.name, outcomes, kept, render_s)


@dataclass(frozen=True)
class ObjectRow:
    """A Table I row: percentages over the object's samples, mean normalised quality.

    ``collision, no_contact, one_side, not_fc, error``: percent of views per failure; with
    ``force_closure_pct`` they sum to 100.
    """

    object_id: str
    name: str
    samples: int
    valid_pct: float
    force_closure_pct: float
    avg_force_closure_pct: float
    strict_avg_force_closure_pct: float
    quality: float
    avpp_pct: float
    collision: float
    no_contact: float
    one_side: float
    not_fc: float
    error: float = 0.0
    seconds: float = 0.0

    def to_dict(self) -> dict:
        return asdict(self)

    # names the demo and older callers used
    @property
    def average_force_closure_pct(self) -> float:
        return self.avg_force_closure_pct

    @property
    def avpp_necessary_pct(self) -> float:
        return self.avpp_pct


def summarize(obj, outcomes: list[SampleOutcome]) -> ObjectRow:
    """Aggregate one object's outcomes (one method) into a Table I row; ``obj`` needs ``id`` and ``name``."""
    n = len(outcomes)

    def pct(values) -> float:
        return round(100.0 * float(np.mean(values)), 1) if n else 0.0

    return ObjectRow(
        object_id=obj.id,
        name=obj.name,
        samples=n,
        valid_pct=pct([o.valid for o in outcomes]),
        force_closure_pct=pct([o.force_closure for o in outcomes]),
        avg_force_closure_pct=pct([o.robust_fc for o in outcomes]),
        strict_avg_force_closure_pct=pct([o.robust_fc_strict for o in outcomes]),
        quality=round(float(np.mean([o.quality for o in outcomes])), 3) if n else 0.0,
        avpp_pct=pct([o.avpp_applied for o in outcomes]),
        **{f: pct([o.failure == f for o in outcomes]) for f in FAILURES},
        seconds=round(float(sum(o.seconds for o in outcomes)), 2),
    )


def mean_row(rows: list[ObjectRow]) -> ObjectRow:
    """The ``mean`` row: the unweighted mean over objects (samples and seconds are summed)."""
    def m(key: str, digits: int = 1) -> float:
        return round(float(np.mean([getattr(r, key) for r in rows])), digits) if rows else 0.0

    pct_keys = ("valid_pct", "force_closure_pct", "avg_force_closure_pct", "strict_avg_force_closure_pct",
                "avpp_pct") + FAILURES
    return ObjectRow(object_id="mean", name="mean", samples=sum(r.samples for r in rows),
                     quality=m("quality", 3), seconds=round(sum(r.seconds for r in rows), 2),
                     **{k: m(k) for k in pct_keys})


def evaluate_objects(objects, hand, predictor, samples_per_object: int = 256, robust_n: int = 300,
                     seed: int = 0, pose: PoseSamplerConfig | None = None, renderer: str = "pybullet",
                     progress=None) -> list[ObjectRow]:
    """Table I of one ``predictor`` on ``objects`` (ObjectModels never used in training), one row each.

    ``progress(object_index, sample_index)`` is called after each sample. Several methods on the same views:
    :func:`training.evaluate.run.run_evaluation`.
    """
    config = HarnessConfig(samples_per_object, robust_n, seed, pose or PoseSamplerConfig(), renderer)
    render = get_renderer(renderer, CameraIntrinsics())
    name = str(getattr(predictor, "model_id", "model"))
    rows = []
    for i, obj in enumerate(objects):
        cb = None if progress is None else (lambda j, i=i: progress(i, j))
        result = evaluate_object(obj, hand, {name: predictor}, config, render, cb)
        rows.append(summarize(obj, result.outcomes[name]))
    return rows


def format_table(rows: list[ObjectRow]) -> str:
    """Plain-text Table I (the paper's columns, the grasp's own FC rate and the failure breakdown)."""
    head = (f"{'object':<24} {'n':>4} {'valid':>6} {'FC':>6} {'avgFC':>6} {'strict':>6} {'quality':>8} "
            f"{'AVPP':>6} {'coll':>5} {'none':>5} {'one':>5} {'notFC':>5}")
    lines = [head, "-" * len(head)]

    def line(r: ObjectRow) -> str:
        return (f"{r.name[:24]:<24} {r.samples:>4} {r.valid_pct:>5.0f}% {r.force_closure_pct:>5.0f}% "
                f"{r.avg_force_closure_pct:>5.0f}% {r.strict_avg_force_closure_pct:>5.0f}% {r.quality:>8.3f} "
                f"{r.avpp_pct:>5.0f}% {r.collision:>4.0f}% {r.no_contact:>4.0f}% {r.one_side:>4.0f}% "
                f"{r.not_fc:>4.0f}%")

    lines += [line(r) for r in rows]
    if rows:
        lines += ["-" * len(head), line(mean_row(rows))]
    return "\n".join(lines)
