"""The README's measured tables match the committed JSON they are written from (issue 24)."""

import os

import pytest

from pipelines.study.errors import StudyError
from pipelines.study.figures import BLOCKS, ROOT, render, stale_blocks


def test_every_figures_block_of_the_readme_matches_its_sources():
    with open(os.path.join(ROOT, "README.md")) as f:
        text = f.read()
    assert "<!-- figures:" in text
    assert stale_blocks(text) == [], "run python -m pipelines.figures"


def test_a_changed_figure_is_found_and_rewritten():
    body = BLOCKS["cpu-kinds"](ROOT)
    text = f"intro\n<!-- figures:cpu-kinds -->\n{body.replace('ms', 'µs', 1)}<!-- /figures:cpu-kinds -->\nend\n"
    assert stale_blocks(text) == ["cpu-kinds"]
    fixed = render(text)
    assert stale_blocks(fixed) == [] and fixed.startswith("intro\n") and fixed.endswith("end\n")


def test_an_unknown_block_is_an_error():
    with pytest.raises(StudyError, match="unknown figures block 'nope'"):
        render("<!-- figures:nope -->\nx\n<!-- /figures:nope -->\n")
