"""Evaluation of a model on labelled data: `run` (a checkpoint or runner over data sources ->
the tasks' metrics, from unified_net.metrics) and `operating_points` (the decoding thresholds
chosen on validation data, for `unified-net tune`)."""
