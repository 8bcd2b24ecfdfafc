"""Test-wide setup: headless rendering before anything imports mujoco; the tiny synthetic dataset."""

import os

import pytest

if not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture(scope="session")
def tiny_jacquard(tmp_path_factory):
    """A 12-image synthetic dataset (64x64) in the Jacquard layout, with index.json (ranet's and the pipelines'
    training and detection tests)."""
    from ranet.synthetic import write_synthetic_jacquard

    return write_synthetic_jacquard(str(tmp_path_factory.mktemp("syn")), 12, seed=3, size=64)
