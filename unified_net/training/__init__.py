"""Masked joint training: the trainer, DDP, throughput bench and the GPU recipe."""
