import os
from pathlib import Path

import pytest
import torch

SHARED_MAPS = Path(__file__).resolve().parents[1].parent / "shared" / "maps"
DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])

os.environ.setdefault("MPLBACKEND", "Agg")


def shared_map(rel: str) -> Path:
    """A file of the real campus data beside the project; skip when it is absent."""
    p = SHARED_MAPS / rel
    if not p.exists():
        pytest.skip(f"real map data not present: {rel}")
    return p


@pytest.fixture(scope="session")
def kaist_like():
    import garl_warp

    return garl_warp.load_map("kaist-like")
