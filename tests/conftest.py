"""Shared test fixtures: the real data folder beside the checkout, skipped where absent."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("UNIFIED_NET_SHARED_DATA", REPO.parent / "shared" / "data"))


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """Path of ../shared/data; tests that need it skip (with the reason) where it is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"real data folder {SHARED_DATA} is absent (set UNIFIED_NET_SHARED_DATA)")
    return SHARED_DATA


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return REPO


@pytest.fixture(scope="session")
def tiny_ckpt(tmp_path_factory, repo_root):
    """configs/tiny.yaml with seeded random weights, heads scaled so that the parser finds
    detections: a real checkpoint for end-to-end runs, not a useful detector."""
    import torch

    from unified_net.core.config import load_config
    from unified_net.model.checkpoint import save_checkpoint
    from unified_net.model.network import UnifiedNet

    cfg = load_config(repo_root / "configs" / "tiny.yaml")
    torch.manual_seed(0)
    model = UnifiedNet(cfg).eval()
    with torch.no_grad():  # untrained heads are near zero; scaled up they give peaks to parse
        for name, p in model.named_parameters():
            if name.startswith("heads.") and name.endswith(".2.weight"):
                p.mul_(50.0)
    path = tmp_path_factory.mktemp("model") / "tiny.pt"
    save_checkpoint(path, model, cfg)
    return path
