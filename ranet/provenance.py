"""Provenance of a result: the project commit, the versions that computed it, the runtime and the CPU.

Every result file (``summary.json``, ``bench.json``, ``grid.json``, ``results.json``, model cards) carries
``"provenance": provenance(...)`` so a figure can be traced to the code, the libraries and the kind of CPU
that produced it a year later. Versions are read from the installed distributions' metadata, so nothing here
imports MuJoCo (``ranet`` never does) or the optional runtimes.
"""

from __future__ import annotations

import functools
import os
import platform
import subprocess
from importlib import metadata

from ranet.cpu import cpu_capability

PACKAGES = ("ranet-grasp", "mujoco", "torch", "numpy", "opencv-python-headless", "mink", "ruckig", "mcap",
            "foxglove-sdk", "safetensors", "openvino", "onnxruntime", "onnx", "ray")
"""The distributions whose versions are recorded (those not installed are left out)."""
PROVENANCE_KEYS = ("recorded", "commit", "dirty", "versions", "runtime", "precision", "cpu")
"""``recorded``: False only in the blocks added to files written before results recorded provenance (their
commit is the file's last commit; versions and CPU are None: they were not recorded)."""
_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(["git", "-C", _ROOT, *args], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


@functools.lru_cache(maxsize=1)
def project_commit() -> tuple[str | None, bool | None]:
    """(commit of the project checkout, whether tracked files differ from it); (None, None) outside git."""
    commit = _git("rev-parse", "HEAD")
    if commit is None:
        return None, None
    status = _git("status", "--porcelain", "--untracked-files=no")
    return commit, (bool(status) if status is not None else None)


@functools.lru_cache(maxsize=1)
def versions() -> dict[str, str]:
    """Python and every installed package of :data:`PACKAGES`, name → version."""
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return out


def provenance(runtime: str | None = None, precision: str | None = None) -> dict:
    """The provenance block of a result computed now (``runtime`` / ``precision``: of the network, if any)."""
    commit, dirty = project_commit()
    cap = cpu_capability()
    return {"recorded": True, "commit": commit, "dirty": dirty, "versions": versions(), "runtime": runtime,
            "precision": precision, "cpu": {**cap.as_dict(), "kind": cap.kind, "cores": os.cpu_count()}}
