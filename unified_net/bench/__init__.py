"""`unified-net bench`: speed measurements, a stage above runtime, export and training:
`inference` (the command: the speed table per backend, and the dispatch to --train and
--profile), `training` (training throughput), `profile` (time per operator type)."""
