"""unified-net: one ResNet encoder + pyramid decoder with pluggable heads for RoboCup perception."""

__version__ = "0.1.0"
