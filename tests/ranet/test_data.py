import json
import math
import os

import cv2
import numpy as np
import pytest

from ranet.data import (
    Augmentation,
    Normalization,
    fill_depth,
    image_angle_to_jacquard,
    jacquard_angle_to_image,
    normalize,
    open_dataset,
    prepare,
    split_entries,
)
from ranet.errors import RanetError


def write_images(stem, h=48, w=64, rgb_suffix="_RGB.png", depth_suffix="_perfect_depth.tiff"):
    rgb = np.zeros((h, w, 3), np.uint8)
    rgb[..., 2] = 200  # red, in the BGR order cv2 writes
    cv2.imwrite(stem + rgb_suffix, rgb)
    depth = np.full((h, w), 0.7, np.float32)
    depth[5, 5] = np.nan
    depth[6, 6] = 0.0
    cv2.imwrite(stem + depth_suffix, depth)


def test_cornell_reader(tmp_path):
    folder = tmp_path / "01"
    folder.mkdir()
    stem = str(folder / "pcd0100")
    write_images(stem, rgb_suffix="r.png", depth_suffix="d.tiff")
    (folder / "pcd0100cpos.txt").write_text(
        "10 20\n30 20\n30 30\n10 30\n"  # opening 20 px along +u, jaw 10
        "NaN NaN\n1 1\n2 2\n3 3\n"  # skipped
        "20 20\n20 0\n30 0\n30 20\n")  # opening 20 px going up on screen: +90°
    ds = open_dataset(tmp_path, "cornell")
    assert len(ds) == 1
    s = ds.load(ds.entries[0])
    assert s.rgb.shape == (48, 64, 3) and s.rgb[0, 0, 0] == 200  # RGB order
    assert np.isfinite(s.depth).all() and s.depth.min() > 0  # holes filled
    assert len(s.grasps) == 2
    g0, g1 = s.grasps
    assert g0.center == pytest.approx((20, 25)) and g0.angle == pytest.approx(0)
    assert (g0.width_px, g0.jaw_px) == pytest.approx((20, 10))
    assert g1.angle == pytest.approx(math.pi / 2)
    with pytest.raises(RanetError, match="object ids"):
        split_entries(ds.entries, "object")


def test_jacquard_reader_both_namings_index_and_depth_choice(tmp_path):
    write_images(str(tmp_path / "sceneA_0"))
    (tmp_path / "sceneA_0_grasps.txt").write_text("20;25;30;16;8\n40;10;-90;12;6\n")
    cv2.imwrite(str(tmp_path / "sceneA_0_mask.png"), np.zeros((48, 64), np.uint8))
    write_images(str(tmp_path / "sceneA_0"), depth_suffix="_stereo_depth.tiff")
    orig = tmp_path / "abc123"  # the original Jacquard naming: <scene>/<id>_<scene>_RGB.png
    orig.mkdir()
    write_images(str(orig / "2_abc123"))
    (orig / "2_abc123_grasps.txt").write_text("10;10;0;10;5\n")
    ds = open_dataset(tmp_path, "jacquard")
    by_name = {e.name: e for e in ds.entries}
    assert set(by_name) == {"sceneA_0", "2_abc123"}
    assert by_name["2_abc123"].object_ids == ("abc123",)
    g = ds.load(by_name["sceneA_0"]).grasps
    assert g[0].center == (20, 25) and g[0].angle == pytest.approx(math.radians(-30))
    assert (g[0].width_px, g[0].jaw_px) == (16, 8)
    assert g[1].angle == pytest.approx(math.pi / 2)
    assert "stereo_depth" in open_dataset(tmp_path, "jacquard", depth="stereo_depth").entries[0].depth_path
    (tmp_path / "index.json").write_text(json.dumps({"scenes": {"sceneA": {"object_ids": [7, 8]}}}))
    ds = open_dataset(tmp_path, "jacquard")
    assert {e.name: e.object_ids for e in ds.entries}["sceneA_0"] == ("7", "8")


def test_angle_conversion_roundtrip():
    for deg in (-89.0, -30.0, 0.0, 45.0, 90.0):
        assert image_angle_to_jacquard(jacquard_angle_to_image(deg)) == pytest.approx(
            deg if deg != -90 else 90) or deg == 90.0


def test_bad_dataset_errors(tmp_path):
    with pytest.raises(RanetError, match="does not exist"):
        open_dataset(tmp_path / "missing", "jacquard")
    with pytest.raises(RanetError, match="choose one of"):
        open_dataset(tmp_path, "imagenet")
    with pytest.raises(RanetError, match="no jacquard images"):
        open_dataset(tmp_path, "jacquard")


def test_splits(tiny_jacquard):
    ds = open_dataset(tiny_jacquard, "jacquard")
    train, test = split_entries(ds.entries, "image", seed=1)
    assert len(train) + len(test) == len(ds) and not {e.name for e in train} & {e.name for e in test}
    assert split_entries(ds.entries, "image", seed=1) == (train, test)
    assert split_entries(ds.entries, "image", seed=2) != (train, test)
    train, test = split_entries(ds.entries, "object", seed=0, test_fraction=0.3)
    assert test and not {o for e in train for o in e.object_ids} & {o for e in test for o in e.object_ids}
    _, everything = split_entries(ds.entries, "all")
    assert len(everything) == len(ds)


@pytest.mark.parametrize("inp", ["rgbd", "rgb", "d"])
def test_normalize_is_its_definition(inp):
    rng = np.random.default_rng(2)
    rgb = rng.integers(0, 256, (48, 40, 3), dtype=np.uint8)
    depth = (0.55 + 0.05 * rng.random((48, 40))).astype(np.float32)
    norm = Normalization(input=inp, size=48)
    d = (depth.astype(np.float64) - depth.mean(dtype=np.float64)) / norm.depth_scale_m
    chans = [np.clip(d, -norm.depth_clip, norm.depth_clip)[None]] if inp != "rgb" else []
    if inp != "d":
        c = rgb.astype(np.float64) / 255.0
        chans.append((c - c.reshape(-1, 3).mean(axis=0)).transpose(2, 0, 1))
    out = normalize(rgb, depth, norm)
    assert out.dtype == np.float32 and out.flags.c_contiguous and out.shape == (len(inp), 48, 40)
    np.testing.assert_allclose(out, np.concatenate(chans), atol=2e-6)


def test_fill_depth():
    d = np.array([[np.nan, 1.0], [0.0, 2.0]], np.float32)
    f = fill_depth(d)
    assert np.isfinite(f).all() and (f > 0).all()
    assert np.all(fill_depth(np.zeros((3, 3))) == 0)


def test_prepare_geometry_no_label_centred_crop(tiny_jacquard):
    ds = open_dataset(tiny_jacquard, "jacquard")
    s = ds.load(ds.entries[0])
    # a 64×96 image: the fixed centred 64×64 square is used whatever the labels
    wide = type(s)(s.name, np.pad(s.rgb, ((0, 0), (16, 16), (0, 0))), np.pad(s.depth, ((0, 0), (16, 16)),
                   mode="edge"), [type(g)((g.center[0] + 16, g.center[1]), g.angle, g.width_px, g.jaw_px)
                                  for g in s.grasps])
    norm = Normalization(size=32)
    a, b = prepare(s, norm), prepare(wide, norm)
    assert a.x.shape == (4, 32, 32)
    np.testing.assert_allclose(a.x, b.x, atol=1e-5)
    np.testing.assert_allclose([g.center for g in a.grasps], [g.center for g in b.grasps], atol=1e-6)
    assert a.grasps[0].width_px == pytest.approx(s.grasps[0].width_px / 2)
    aug1 = prepare(s, norm, np.random.default_rng(0), Augmentation())
    aug2 = prepare(s, norm, np.random.default_rng(0), Augmentation())
    np.testing.assert_array_equal(aug1.x, aug2.x)
    assert not np.allclose(aug1.x, a.x)
    assert os.path.isfile(ds.entries[0].rgb_path)


def test_object_split_keeps_images_sharing_objects_together_and_drops_none():
    from ranet.data import Entry

    # Cornell-like: each object seen in several images; plus multi-object scenes chaining objects together
    entries = [Entry(f"img{i}", "", "", "", (f"obj{i // 3}",)) for i in range(30)]
    entries += [Entry(f"pile{i}", "", "", "", (f"p{i}", f"p{i + 1}")) for i in range(0, 10, 2)]
    train, test = split_entries(entries, "object", seed=3, test_fraction=0.3)
    assert len(train) + len(test) == len(entries)
    assert not {o for e in train for o in e.object_ids} & {o for e in test for o in e.object_ids}
    assert 0.2 <= len(test) / len(entries) <= 0.4
    # a different seed gives a different partition, the same seed the same one
    assert split_entries(entries, "object", seed=3, test_fraction=0.3) == (train, test)
    assert split_entries(entries, "object", seed=4, test_fraction=0.3) != (train, test)
