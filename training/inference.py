"""Network glue of the inference service: cached predictors + the shared pipeline.

:func:`predict_grasp` is the one entry point used by ``POST /grasp`` and
``depthgrasp predict``: it picks the predictor (the default one, loaded once, or
one per requested model id, kept in a small LRU cache) and runs
:func:`shared.inference.pipeline.run_grasp_pipeline`.
"""

from __future__ import annotations

import threading
from collections import OrderedDict

from shared.geometry.camera import CameraIntrinsics
from shared.inference.depth_io import DepthLimits
from shared.inference.pipeline import GraspOptions, GraspResult, run_grasp_pipeline
from shared.inference.predictor import Predictor
from training.predictor import load_predictor
from training.registry import ModelRegistry

DEFAULT_KEY = "__default__"


class PredictorCache:
    """Thread-safe LRU of loaded predictors (:class:`shared.inference.predictor.Predictor`) keyed by
    model id (None = default model).

    ``registry``: where model ids are looked up (None: ``DEPTHGRASP_HOME/models``);
    ``default_id``: the default model (None: bundled, else the registry's newest complete one);
    ``max_models``: how many non-default models stay loaded.
    """

    def __init__(self, registry: ModelRegistry | str | None = None, default_id: str | None = None,
                 max_models: int = 4, device: str = "cpu"):
        self._registry_root = registry
        self.default_id = default_id
        self.max_models = max_models
        self.device = device
        self._models: OrderedDict[str, Predictor] = OrderedDict()
        self._default: Predictor | None = None
        self._lock = threading.Lock()

    @property
    def registry(self) -> ModelRegistry:
        root = self._registry_root
        return root if isinstance(root, ModelRegistry) else ModelRegistry(root)

    @property
    def default(self) -> Predictor | None:
        """The default predictor when already loaded (None before :meth:`load_default`)."""
        return self._default

    def load_default(self) -> Predictor:
        """Load (once) the default model: the bundled one, else the registry's newest complete one."""
        with self._lock:
            if self._default is None:
                self._default = load_predictor(self.default_id, self.registry, self.device)
            return self._default

    def get(self, model_id: str | None = None) -> Predictor:
        """The predictor of ``model_id`` (None or the default's id: the default model); NotFound if absent."""
        if model_id is None or (self._default is not None and model_id == self._default.model_id):
            return self.load_default()
        with self._lock:
            if model_id in self._models:
                self._models.move_to_end(model_id)
                return self._models[model_id]
        predictor = load_predictor(model_id, self.registry, self.device)  # outside the lock: slow
        with self._lock:
            self._models[model_id] = predictor
            while len(self._models) > self.max_models:
                self._models.popitem(last=False)
        return predictor


_shared_cache: PredictorCache | None = None
_shared_lock = threading.Lock()


def shared_cache() -> PredictorCache:
    """The process-wide cache used when none is passed (the CLI)."""
    global _shared_cache
    with _shared_lock:
        if _shared_cache is None:
            _shared_cache = PredictorCache()
        return _shared_cache


def set_torch_threads(n: int) -> None:
    """Limit torch's intra-op threads (1 is fastest for single-image requests on a few busy cores)."""
    import torch

    if n > 0 and torch.get_num_threads() != n:
        torch.set_num_threads(n)


def predict_grasp(
    data: bytes,
    filename: str | None,
    options: GraspOptions,
    cache: PredictorCache | None = None,
    limits: DepthLimits = DepthLimits(),
    camera_file: CameraIntrinsics | None = None,
) -> GraspResult:
    """Depth upload bytes -> grasp (see :func:`shared.inference.pipeline.run_grasp_pipeline`).

    The model is ``options.model`` (None: the default model of ``cache``); ``camera_file``: the upload's
    intrinsics read from a camera file. Raises :class:`shared.errors.DepthgraspError` subclasses on bad
    input or unknown model / hand.
    """
    cache = cache or shared_cache()
    predictor = cache.get(options.model)
    return run_grasp_pipeline(data, filename, options, predictor, None, limits, camera_file)
