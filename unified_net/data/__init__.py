"""Training data: the dataset sources, augmentation, targets through the tasks, mixed-source sampling and GPU data packs."""
