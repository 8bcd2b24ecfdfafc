"""What is committed can be trusted: no lock files or machine paths, and results tied to exact weights (issue 24)."""

import hashlib
import json
import os
import re
import subprocess

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MACHINE_PATH = re.compile(r"(?<![\w.])/(tmp|root|work|home)/")


def _tracked(*patterns: str) -> list[str]:
    out = subprocess.run(["git", "-C", ROOT, "ls-files", *patterns], capture_output=True, text=True)
    if out.returncode != 0:
        pytest.skip("not a git checkout")
    return out.stdout.split()


def test_no_lock_files_are_committed():
    assert [p for p in _tracked() if os.path.basename(p) == ".lock"] == []


def test_no_machine_paths_in_the_docs_and_results():
    bad = []
    for path in _tracked("README.md", "docs/*.md", "docs/*.json", "ranet/weights/*", "robot/README.md"):
        if path.endswith((".md", ".json")):
            with open(os.path.join(ROOT, path)) as f:
                bad += [f"{path}: {m.group(0)}" for m in MACHINE_PATH.finditer(f.read())]
    assert bad == []


def test_results_that_name_an_uncommitted_checkpoint_carry_the_sha256_of_a_committed_one():
    """The comparison study (docs/results*, its own runs/ folders) is left out: it trains a dozen networks whose
    weights are not committed by design (docs/compare.md; only the two baselines are shipped, with model cards),
    so there is no committed file to point to; its results name their run folders."""
    tracked = set(_tracked())
    hashes = {}
    for path in (p for p in tracked if p.endswith(".safetensors")):
        with open(os.path.join(ROOT, path), "rb") as f:
            hashes[hashlib.sha256(f.read()).hexdigest()] = path
    checked = 0
    for path in _tracked("docs/*.json"):
        if path.startswith(("docs/results/", "docs/results_quick/")):
            continue
        with open(os.path.join(ROOT, path)) as f:
            data = json.load(f)
        named = set(re.findall(r'"checkpoint": "([^"]+\.safetensors)"', json.dumps(data)))
        if not named - tracked:
            continue
        assert data.get("checkpoint_sha256") in hashes, f"{path} names {named - tracked} without a committed sha256"
        checked += 1
    assert checked > 0
