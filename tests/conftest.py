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


@pytest.fixture
def task_plugin(tmp_path_factory):
    """Registers task types the way an installed plugin does: a distribution's metadata with
    entry points of the group `unified_net.tasks`, on sys.path for the test only.
    Call it as task_plugin({"type_name": "module:Class"}, distribution="name", version="1.0") -> the
    site folder; task_plugin.uninstall(site) takes it off sys.path again."""
    import importlib
    import sys

    from unified_net.core import registry

    folders = []

    def install(entry_points: dict[str, str], distribution: str = "unified-net-test-plugin", version: str = "0.1.0") -> Path:
        site = tmp_path_factory.mktemp("site")
        info = site / f"{distribution.replace('-', '_')}-{version}.dist-info"
        info.mkdir()
        (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {distribution}\nVersion: {version}\n")
        (info / "entry_points.txt").write_text(f"[{registry.GROUP}]\n" + "".join(f"{k} = {v}\n" for k, v in entry_points.items()))
        sys.path.insert(0, str(site))
        folders.append(str(site))
        importlib.invalidate_caches()
        registry.reload()
        return site

    def uninstall(site: Path) -> None:
        folders.remove(str(site))
        sys.path.remove(str(site))
        registry.reload()

    install.uninstall = uninstall
    yield install
    for folder in folders:
        sys.path.remove(folder)
    registry.reload()
