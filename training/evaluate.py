"""The paper's Table I on unseen objects: render, infer, AVPP, then judge against the full object model.

For each object, ``samples_per_object`` random poses are drawn (the training pose distribution), a depth
image is rendered, and the grasp pipeline (:func:`shared.inference.pipeline.grasp_from_depth`: Z-Compensation,
the network, AVPP) returns a grasp in the camera frame. It is moved into the object frame with the known
pose (never shown to the network) and scored with the analytic tools:

* **valid**: the open hand is collision-free with the full object mesh after AVPP (an invalid grasp counts
  as not force closure, quality 0, as in the paper);
* **force closure** of the grasp itself after closing the hand;
* **average force closure**: :func:`shared.grasping.robustness.robust_force_closure` over ``robust_n``
  displaced copies (10 mm / 5 degrees), the paper's robustness column;
* **quality**: epsilon normalised by the object wrench space (the paper's scale; 0 unless FC);
* **AVPP necessary**: AVPP shifted the hand.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from shared.errors import InvalidInput
from shared.geometry.camera import CameraIntrinsics
from shared.geometry.pose import invert
from shared.grasping.evaluate import evaluate_grasp
from shared.grasping.robustness import robust_force_closure
from shared.inference.pipeline import GraspOptions, grasp_from_depth
from shared.rendering.base import get_renderer
from shared.rendering.poses import PoseSamplerConfig
from shared.rendering.views import render_view


@dataclass(frozen=True)
class SampleOutcome:
    """One evaluated view of one object (fractions are in [0, 1], quality normalised)."""

    object_id: str
    valid: bool
    force_closure: bool
    robust_fc: float
    quality: float
    avpp_applied: bool
    avpp_shift_m: float


@dataclass(frozen=True)
class ObjectRow:
    """A Table I row: percentages over the object's samples, mean normalised quality."""

    object_id: str
    name: str
    samples: int
    valid_pct: float
    force_closure_pct: float
    average_force_closure_pct: float
    quality: float
    avpp_necessary_pct: float

    def to_dict(self) -> dict:
        return asdict(self)


def evaluate_sample(obj, hand, predictor, depth, T_cam_obj, camera: CameraIntrinsics, robust_n: int,
                    rng: np.random.Generator) -> SampleOutcome:
    """Infer on ``depth`` and judge the grasp on the full model of ``obj`` posed at ``T_cam_obj``."""
    options = GraspOptions(fx=camera.fx, fy=camera.fy, cx=camera.cx, cy=camera.cy, hand=hand.name)
    result = grasp_from_depth(depth, options, predictor, hand)
    T_obj_gcp = invert(T_cam_obj) @ result.T_cam_gcp
    ev = evaluate_grasp(obj, hand, T_obj_gcp)
    fc = bool(ev.valid and ev.force_closure)
    robust = 0.0
    if ev.valid and robust_n > 0:
        robust = robust_force_closure(obj, hand, T_obj_gcp, n=robust_n, rng=rng, quality=False).fraction_fc
    return SampleOutcome(
        object_id=obj.id,
        valid=bool(ev.valid),
        force_closure=fc,
        robust_fc=float(robust),
        quality=float(ev.quality_normalized) if fc else 0.0,
        avpp_applied=bool(result.avpp.applied),
        avpp_shift_m=float(result.avpp.shift_m),
    )


def summarize(obj, outcomes: list[SampleOutcome]) -> ObjectRow:
    """Aggregate one object's outcomes into a Table I row."""
    n = len(outcomes)

    def pct(values) -> float:
        return round(100.0 * float(np.mean(values)), 1) if n else 0.0

    return ObjectRow(
        object_id=obj.id,
        name=obj.name,
        samples=n,
        valid_pct=pct([o.valid for o in outcomes]),
        force_closure_pct=pct([o.force_closure for o in outcomes]),
        average_force_closure_pct=pct([o.robust_fc for o in outcomes]),
        quality=round(float(np.mean([o.quality for o in outcomes])), 3) if n else 0.0,
        avpp_necessary_pct=pct([o.avpp_applied for o in outcomes]),
    )


def evaluate_objects(objects, hand, predictor, samples_per_object: int = 256, robust_n: int = 300,
                     seed: int = 0, pose: PoseSamplerConfig | None = None, renderer: str = "pybullet",
                     progress=None) -> list[ObjectRow]:
    """Table I for ``objects`` (ObjectModels never used in training), one row each.

    ``progress(object_index, sample_index)`` is called after each sample.
    """
    if samples_per_object <= 0:
        raise InvalidInput(f"samples_per_object must be positive, got {samples_per_object}")
    if robust_n < 0:
        raise InvalidInput(f"robust_n must be >= 0, got {robust_n}")
    pose = pose or PoseSamplerConfig()
    camera = CameraIntrinsics()
    render = get_renderer(renderer, camera)
    rows = []
    for i, obj in enumerate(objects):
        rng = np.random.default_rng([seed, i])
        hull = np.asarray(obj.mesh.convex_hull.vertices, dtype=float)
        outcomes = []
        for j in range(samples_per_object):
            depth, T_cam_obj = render_view(obj, hull, render, pose, rng)
            outcomes.append(evaluate_sample(obj, hand, predictor, depth, T_cam_obj, camera, robust_n, rng))
            if progress is not None:
                progress(i, j)
        rows.append(summarize(obj, outcomes))
    return rows


def format_table(rows: list[ObjectRow]) -> str:
    """Plain-text Table I (the paper's columns plus the grasp's own force-closure rate)."""
    head = f"{'object':<28} {'n':>4} {'valid':>6} {'FC':>6} {'avgFC':>6} {'quality':>8} {'AVPP':>6}"
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(f"{r.name[:28]:<28} {r.samples:>4} {r.valid_pct:>5.0f}% {r.force_closure_pct:>5.0f}% "
                     f"{r.average_force_closure_pct:>5.0f}% {r.quality:>8.3f} {r.avpp_necessary_pct:>5.0f}%")
    if rows:
        mean = lambda k: float(np.mean([getattr(r, k) for r in rows]))  # noqa: E731
        lines.append("-" * len(head))
        lines.append(f"{'mean':<28} {sum(r.samples for r in rows):>4} {mean('valid_pct'):>5.0f}% "
                     f"{mean('force_closure_pct'):>5.0f}% {mean('average_force_closure_pct'):>5.0f}% "
                     f"{mean('quality'):>8.3f} {mean('avpp_necessary_pct'):>5.0f}%")
    return "\n".join(lines)
