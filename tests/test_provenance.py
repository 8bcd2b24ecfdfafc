"""Every committed result file says which code, libraries and CPU produced it (issue 23)."""

import json
import os
import re
import subprocess

import pytest

from ranet.provenance import PROVENANCE_KEYS, provenance

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
NEEDED_VERSIONS = ("python", "mujoco", "torch", "numpy")


def _committed_results() -> list[str]:
    out = subprocess.run(["git", "-C", ROOT, "ls-files", "docs/*.json", "ranet/weights/*.json"],
                         capture_output=True, text=True)
    if out.returncode != 0:
        pytest.skip("not a git checkout")
    return out.stdout.split()


def _check(block: dict, where: str) -> None:
    assert set(PROVENANCE_KEYS) <= set(block), f"{where}: provenance lacks {set(PROVENANCE_KEYS) - set(block)}"
    assert block["commit"] is None or re.fullmatch(r"[0-9a-f]{40}", block["commit"]), where
    if block["recorded"]:
        assert block["commit"], where
        assert all(k in block["versions"] for k in NEEDED_VERSIONS), f"{where}: versions {block['versions']}"
        assert {"native_bf16", "amx", "avx512_bf16", "kind", "onednn_max_isa"} <= set(block["cpu"]), where
    else:  # written before provenance was recorded: the file's own commit stands in
        assert block["commit"] and "not recorded" in block["note"], where


def test_a_block_made_now_names_commit_versions_runtime_and_cpu():
    block = provenance("openvino", "fp32")
    _check(block, "provenance()")
    assert block["runtime"] == "openvino" and block["precision"] == "fp32" and block["recorded"]
    assert json.loads(json.dumps(block)) == block


def test_every_committed_result_file_carries_provenance():
    files = _committed_results()
    assert len(files) > 50
    for path in files:
        with open(os.path.join(ROOT, path)) as f:
            text = f.read()
        assert "NaN" not in text and "Infinity" not in text, f"{path} is not valid JSON (NaN/Infinity)"
        data = json.loads(text)
        assert isinstance(data.get("provenance"), dict), f"{path} has no provenance block"
        _check(data["provenance"], path)
