"""Stage 4, evaluate: pairwise accuracy, Kendall tau, VOC, calibration, reports (``rdino evaluate``) and offline
scoring of recorded trajectories (``rdino score``)."""
