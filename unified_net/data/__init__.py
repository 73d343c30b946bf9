"""Datasets, augmentation, mixed-source sampling and the synthetic scene renderer."""
