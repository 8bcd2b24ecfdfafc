"""pipelines.families: the family table and a rendered gallery; a bad family name is one line, exit 2."""

import subprocess
import sys

import cv2

from pipelines.study.gallery import family_table, render_gallery
from scenes.objects import FAMILIES, HELD_OUT_FAMILIES


def test_table_lists_every_family_once_with_its_split_side():
    rows = family_table()
    assert [r["family"] for r in rows] == list(FAMILIES)
    assert {r["family"] for r in rows if r["held_out"]} == set(HELD_OUT_FAMILIES)


def test_gallery_has_one_labelled_tile_per_object(tmp_path):
    out = tmp_path / "g.png"
    assert render_gallery(str(out), ("cup", "coin", "tool"), per_family=1, tile=64, columns=2) == 3
    img = cv2.imread(str(out))
    assert img.shape == (128, 128, 3)
    assert img[64:, 64:].max() == 0  # the fourth tile is blank padding
    assert img[:64, :64].std() > 5  # an object on the table, not a flat colour


def test_unknown_family_is_one_line_exit_2():
    r = subprocess.run([sys.executable, "-m", "pipelines.families", "--families", "spoon"], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "unknown object family 'spoon'" in lines[0] and "bottle" in lines[0]
