"""Synthetic scenes and match logs rendered with exact labels."""
