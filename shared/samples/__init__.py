"""Training-sample labelling: ground-truth grasp selection (``selection``)."""
