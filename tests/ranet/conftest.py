import pytest
import torch

torch.set_num_threads(2)


@pytest.fixture(scope="session")
def tiny_jacquard(tmp_path_factory):
    """A 12-image synthetic dataset (64×64) in the Jacquard layout, with index.json."""
    from ranet.synthetic import write_synthetic_jacquard

    return write_synthetic_jacquard(str(tmp_path_factory.mktemp("syn")), 12, seed=3, size=64)
