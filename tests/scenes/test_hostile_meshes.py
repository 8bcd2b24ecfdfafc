"""Hostile mesh folders: huge files are refused before they are read, wrong units get a hint, in bounded time."""

import struct
import time

import numpy as np
import pytest

from scenes.errors import SceneError
from scenes.meshes import MAX_MESH_BYTES, MAX_TRIANGLES
from scenes.objects import load_mesh_objects


def _sparse_stl(path, n_facets: int) -> None:
    """A binary STL whose header and size claim ``n_facets`` facets (zeros: sparse on disk, costs nothing)."""
    with open(path, "wb") as f:
        f.write(b"\0" * 80 + struct.pack("<I", n_facets))
        f.truncate(84 + 50 * n_facets)


def _cube_obj(path, side: float) -> None:
    corners = [(x, y, z) for x in (0, side) for y in (0, side) for z in (0, side)]
    lines = [f"v {x} {y} {z}" for x, y, z in corners] + ["f 1 2 4 3", "f 5 6 8 7", "f 1 2 6 5", "f 3 4 8 7"]
    path.write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize("n_facets, needle", [(10_000_000, "MB, more than"), (MAX_TRIANGLES + 1, "triangles")])
def test_huge_meshes_are_refused_quickly(tmp_path, n_facets, needle):
    _sparse_stl(tmp_path / "huge.stl", n_facets)
    assert (84 + 50 * n_facets > MAX_MESH_BYTES) == (needle == "MB, more than")
    t0 = time.perf_counter()
    with pytest.raises(SceneError, match=needle):
        load_mesh_objects(tmp_path)
    assert time.perf_counter() - t0 < 5.0


@pytest.mark.parametrize("side, scale_hint", [(40.0, "0.001"), (4.0, "0.01"), (0.00004, "1000")])
def test_wrong_units_name_the_scale_that_fits(tmp_path, side, scale_hint):
    _cube_obj(tmp_path / "cube.obj", side)
    with pytest.raises(SceneError, match=rf"try --object-scale {scale_hint}\)"):
        load_mesh_objects(tmp_path)
    (obj,) = load_mesh_objects(tmp_path, scale=float(scale_hint))  # the hinted scale loads a 4 cm cube
    pts = obj.points_local
    assert np.ptp(pts, axis=0) == pytest.approx([0.04] * 3, abs=1e-6)


def test_degenerate_mesh_is_one_clear_error(tmp_path):
    (tmp_path / "flat.obj").write_text("v 0 0 0\nv 0.04 0 0\nv 0 0.04 0\nv 0.04 0.04 0\nf 1 2 3\nf 2 4 3\n")
    with pytest.raises(SceneError, match="flat or degenerate"):
        load_mesh_objects(tmp_path)
