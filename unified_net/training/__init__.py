"""Masked joint training: the trainer, DDP and the GPU recipe."""
