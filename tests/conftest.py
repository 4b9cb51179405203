import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))


def pytest_collection_modifyitems(config, items):
    try:
        import torch

        has_cuda = torch.cuda.is_available()
    except ImportError:
        has_cuda = False
    skip = pytest.mark.skip(reason="needs a CUDA device")
    for item in items:
        if "cuda" in item.keywords and not has_cuda:
            item.add_marker(skip)


@pytest.fixture(scope="session")
def skin():
    """The synthetic head (mm), loaded once for the synth tests."""
    from strandcap.synth.head import load_head

    return load_head()


@pytest.fixture(scope="session")
def query(skin):
    from strandcap.geometry import MeshQuery

    return MeshQuery(skin)
