"""The grasp critic: crops in the grasp's frame, weights on disk, scores."""

import json
import math

import numpy as np
import pytest
import torch

from ranet.critic import Critic, CriticConfig, GraspCritic, TrialSet, grasp_crops, load_critic, save_critic
from ranet.errors import RanetError


def _bar_scene(size=128, z_table=0.7, z_top=0.65):
    """A depth image of a table with a bar 10 px wide (along u) and 60 px long (along v) centred at (64, 64)."""
    d = np.full((size, size), z_table, np.float32)
    d[34:94, 59:69] = z_top
    return d


def test_the_crop_turns_with_the_grasp_so_the_closing_direction_runs_along_x():
    d = _bar_scene()
    cfg = CriticConfig()
    across, along = grasp_crops(d, [(64, 64, 0.0, 20.0), (64, 64, math.pi / 2, 20.0)], cfg)
    c = cfg.crop_px // 2
    on = lambda crop: crop[0] < 0.5 * (0.05 / cfg.depth_scale_m)  # noqa: E731 - at the bar's top (0 relative)
    # closing across the bar (angle 0: along +u): the bar is narrow along x and long along y
    assert on(across)[c, :].sum() < on(across)[:, c].sum()
    # closing along it (the crop turned by 90 degrees): the other way round
    assert on(along)[c, :].sum() > on(along)[:, c].sum()
    assert across[0].min() == pytest.approx(0.0) and across[0].max() == pytest.approx(0.05 / cfg.depth_scale_m)
    # the finger channel: two bars at +- width / 2 along x, the same in every row
    cols = np.flatnonzero(across[1][0] > 0)
    xs = (cols - (cfg.crop_px - 1) / 2) * cfg.px_per_sample
    assert len(cols) >= 2 and np.all(np.abs(np.abs(xs) - 10.0) <= cfg.finger_px / 2)
    assert np.array_equal(across[1], np.repeat(across[1][:1], cfg.crop_px, axis=0))
    with pytest.raises(RanetError, match="H x W"):
        grasp_crops(d[None], [(64, 64, 0.0, 20.0)])


def test_the_context_channel_sees_the_whole_of_a_bar_the_grasp_window_cuts():
    d = _bar_scene()  # the bar: 60 px long along v, more than the 48-sample window's 72 px ... at 1.5 px a sample
    cfg = CriticConfig(span_px=36.0, context_px=120.0)  # a 36 px window sees only a part; a 120 px one all of it
    x = grasp_crops(d, [(64, 64, 0.0, 20.0)], cfg)[0]
    assert x.shape == (3, cfg.crop_px, cfg.crop_px) and cfg.input_names == ("depth", "fingers", "context")
    c = cfg.crop_px // 2
    on = lambda ch: np.flatnonzero(x[ch][:, c] < 0.5)  # noqa: E731 - rows along the jaw on the bar's top
    assert len(on(0)) == cfg.crop_px  # the narrow window is on the bar from edge to edge
    rows = on(2)  # the wide one ends where the bar ends: 60 px of 120 px, half its rows
    assert 0 < rows[0] and rows[-1] < cfg.crop_px - 1 and abs(len(rows) - cfg.crop_px * 60 / 120) <= 2
    # it is the depth channel of a critic with the wider window, the same top
    np.testing.assert_array_equal(x[2], grasp_crops(d, [(64, 64, 0.0, 20.0)], cfg.context_window())[0, 0])
    # and it comes before the colour channels
    both = CriticConfig(context_px=120.0, rgb=True)
    assert both.input_names == ("depth", "fingers", "context", "red", "green", "blue") and both.in_channels == 6
    rgb = np.zeros((128, 128, 3), np.uint8)
    np.testing.assert_array_equal(grasp_crops(d, [(64, 64, 0.0, 20.0)], both, rgb)[0, 2],
                                  grasp_crops(d, [(64, 64, 0.0, 20.0)], CriticConfig(context_px=120.0))[0, 2])


def test_the_crop_is_relative_to_the_grasps_top_so_the_same_shape_higher_up_gives_the_same_crop():
    low, high = _bar_scene(), _bar_scene(z_table=0.6, z_top=0.55)
    a = grasp_crops(low, [(64, 64, 0.3, 24.0)])
    b = grasp_crops(high, [(64, 64, 0.3, 24.0)])
    np.testing.assert_allclose(a, b, atol=1e-5)


def test_saved_critic_loads_with_its_config_and_scores_alike(tmp_path):
    torch.manual_seed(0)
    model = GraspCritic(CriticConfig(channels=(8, 16, 16, 16), hidden=16)).eval()
    path = save_critic(str(tmp_path / "c"), model, {"epoch": 3})
    meta = json.loads((tmp_path / "c" / "critic.json").read_text())
    assert meta["epoch"] == 3 and meta["critic"]["channels"] == [8, 16, 16, 16]
    assert load_critic(str(tmp_path / "c")).cfg == model.cfg
    d = _bar_scene()
    g = [(64, 64, 0.0, 20.0), (64, 64, math.pi / 2, 20.0), (20, 20, 0.1, 30.0)]
    a, b = Critic(model).score(d, g), Critic(path).score(d, g)
    np.testing.assert_allclose(a, b, rtol=1e-5)
    assert a.shape == (3,) and np.all((a > 0) & (a < 1))
    assert Critic(model).score(d, []).shape == (0,)


@pytest.mark.parametrize("damage, needle", [("missing", "does not exist"), ("weights", "bad critic weights"),
                                             ("config", "bad critic config")])
def test_a_missing_or_corrupt_critic_is_a_ranet_error(tmp_path, damage, needle):
    save_critic(str(tmp_path / "c"), GraspCritic(CriticConfig(channels=(8, 8), hidden=8)), {})
    if damage == "missing":
        (tmp_path / "c" / "critic.safetensors").unlink()
    elif damage == "weights":
        (tmp_path / "c" / "critic.safetensors").write_bytes(b"not safetensors")
    else:
        (tmp_path / "c" / "critic.json").write_text("{")
    with pytest.raises(RanetError, match=needle):
        load_critic(str(tmp_path / "c"))


def test_trial_set_crops_every_grasp_of_every_image_in_order():
    from ranet.grasp import Grasp2D

    t = TrialSet()
    d0, d1 = _bar_scene(), _bar_scene(z_table=0.6, z_top=0.58)
    t.add("a", d0, [Grasp2D((64, 64), 0.0, 20.0, 8.0)], [Grasp2D((64, 64), math.pi / 2, 20.0, 8.0)])
    t.add("b", d1, [], [Grasp2D((30, 30), 0.2, 25.0, 8.0)])
    assert t.held == [True, False, False] and t.image == [0, 0, 1]
    crops = t.depth_crops(CriticConfig())
    assert crops.dtype == np.float16 and crops.shape == (3, 48, 48)
    np.testing.assert_allclose(crops[2], grasp_crops(d1, [t.grasps[2]])[0, 0], atol=2e-3)


def test_mirrored_scoring_averages_the_logit_of_a_grasp_and_its_three_mirror_images():
    torch.manual_seed(2)
    model = GraspCritic(CriticConfig(channels=(8, 8, 8), hidden=8)).eval()
    d = _bar_scene()
    d[40:50, 20:30] = 0.6  # something off to one side, so that the mirror images differ
    g = [(64, 64, 0.2, 20.0), (30, 40, -0.7, 28.0)]
    x = torch.from_numpy(grasp_crops(d, g))
    with torch.no_grad():
        logits = torch.stack([model(x), model(x.flip(3)), model(x.flip(2)), model(x.flip((2, 3)))])
    np.testing.assert_allclose(Critic(model).score(d, g), torch.sigmoid(logits.mean(0)).numpy(), rtol=1e-5)
    np.testing.assert_allclose(Critic(model, mirrors=False).score(d, g), torch.sigmoid(logits[0]).numpy(), rtol=1e-5)
    assert not np.allclose(logits[0].numpy(), logits[1].numpy())


def test_the_shipped_critic_loads_and_prefers_closing_across_a_bar_to_closing_along_it():
    from ranet.critic import DEFAULT_CRITIC

    c = Critic(DEFAULT_CRITIC)
    across, along = c.score(_bar_scene(), [(64, 64, 0.0, 22.0), (64, 64, math.pi / 2, 22.0)])
    assert 0 <= along < across <= 1


def test_an_ensemble_averages_its_members_logits_and_names_every_member(tmp_path):
    from ranet.critic import critic_sha256

    torch.manual_seed(3)
    a = GraspCritic(CriticConfig(channels=(8, 8, 8), hidden=8)).eval()
    b = GraspCritic(CriticConfig(channels=(8, 16, 16), hidden=16)).eval()  # another size, the same crop
    pa, pb = save_critic(str(tmp_path / "a"), a, {}), save_critic(str(tmp_path / "b"), b, {})
    d = _bar_scene()
    g = [(64, 64, 0.2, 20.0), (30, 40, -0.7, 28.0), (64, 64, math.pi / 2, 22.0)]
    x = torch.from_numpy(grasp_crops(d, g))
    with torch.no_grad():
        mean_logit = 0.5 * (a(x) + b(x))
    for ens in (Critic(f"{pa},{pb}", mirrors=False), Critic([a, b], mirrors=False)):
        np.testing.assert_allclose(ens.score(d, g), torch.sigmoid(mean_logit).numpy(), rtol=1e-5)
    assert not np.allclose(Critic(pa, mirrors=False).score(d, g), Critic(f"{pa},{pb}", mirrors=False).score(d, g))
    assert critic_sha256(f"{pa},{pb}") == f"{critic_sha256(pa)},{critic_sha256(pb)}"
    with pytest.raises(RanetError, match="does not exist"):
        Critic(f"{pa},{tmp_path / 'missing'}")
    with pytest.raises(RanetError, match="empty name"):
        Critic(f"{pa},")
    other = save_critic(str(tmp_path / "c"), GraspCritic(CriticConfig(crop_px=32, channels=(8, 8), hidden=8)), {})
    with pytest.raises(RanetError, match="crop geometry"):
        Critic(f"{pa},{other}")


def test_a_colour_critic_sees_the_edge_between_two_touching_objects_of_one_height():
    from ranet.critic import rgb_crops

    d = np.full((128, 128), 0.65, np.float32)  # two boxes side by side, one top: no edge in the depth
    rgb = np.zeros((128, 128, 3), np.uint8)
    rgb[:, :64] = (200, 40, 40)
    rgb[:, 64:] = (40, 40, 200)
    cfg = CriticConfig(rgb=True)
    g = [(64, 64, 0.0, 20.0), (64, 64, math.pi / 2, 20.0)]
    across, along = grasp_crops(d, g, cfg, rgb)
    assert across.shape == (5, 48, 48) and np.allclose(across[0], 0.0)
    assert np.array_equal(across[:2], grasp_crops(d, g, CriticConfig())[0])  # the depth channels are as before
    # each window's mean colour is taken out: what is left is which side of the edge a sample lies on
    np.testing.assert_allclose(across[2:].mean(axis=(1, 2)), 0.0, atol=1e-6)
    red = across[2]
    assert red[:, :20].mean() > 0.5 and red[:, -20:].mean() < -0.5  # closing across: the edge runs along y
    red = along[2]
    assert abs(red[:, :20].mean() - red[:, -20:].mean()) < 0.1  # turned by 90 degrees: along y instead
    assert abs(red[:20].mean() - red[-20:].mean()) > 1.0
    assert rgb_crops(rgb, g, cfg).dtype == np.uint8
    with pytest.raises(RanetError, match="colour"):
        grasp_crops(d, g, cfg)
    with pytest.raises(RanetError, match="128 x 128 x 3"):
        grasp_crops(d, g, cfg, rgb[:64])

