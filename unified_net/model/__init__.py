"""The network: ResNet backbone, pyramid neck, task heads bound by the tasks, and checkpoints."""
