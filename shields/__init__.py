"""Safety shields: FastSLAM, the decision block, baselines and the wrapper."""
