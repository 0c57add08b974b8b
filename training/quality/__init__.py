"""A learned grasp-quality scorer (after Dex-Net 2.0's GQ-CNN) that ranks candidate grasps on the depth.

* :mod:`training.quality.data`: labelled candidates from built-in objects (full-mesh force closure);
* :mod:`training.quality.net`: grasp-aligned depth crops and the scoring network;
* :mod:`training.quality.train`: training on those labels;
* :mod:`training.quality.policy`: the ranked predictor used by ``POST /grasp`` by default.
"""
