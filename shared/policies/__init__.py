"""Grasp policies between perception and grasp selection (in the spirit of gqcnn's policies).

A *predictor* maps a network input, the (h, w) float32 depth in metres of the segmented object seen by the
network's virtual camera and Z-compensated (:mod:`shared.inference.zcomp`), to one grasp ``(x, y, z, roll,
pitch, yaw)`` (metres, radians, extrinsic X-Y-Z) of the GCP in that camera's optical frame. The pipeline
(:func:`shared.inference.pipeline.grasp_from_depth`) undoes Z-compensation and resampling and runs AVPP.

* :mod:`shared.policies.heuristic`: a geometric baseline from the object's points (no training);
* :mod:`shared.policies.candidates`: candidate poses around seed grasps, sized to the observed points;
* :mod:`shared.policies.ranking`: pick the best candidate with a scorer (a learned grasp-quality network).
"""
