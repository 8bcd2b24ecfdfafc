"""--place bin (pick's default): lifted objects are carried to the bin and released; the round and its log say
where each object ended; the bin changes nothing before the first placement."""

import json

import numpy as np
from mcap.reader import make_reader

from pipelines.picking import RoundConfig, run_round
from scenes.scene import BIN_BODY, build_scene


def test_the_demo_round_puts_every_cleared_object_in_the_bin(tmp_path):
    log = tmp_path / "demo.mcap"
    res = run_round(RoundConfig(scene="clutter", planner="oracle", seed=0, place="bin"), log_path=str(log))
    assert res.removed >= 4 and len(res.ended) == res.objects
    assert sum(e["where"] == "bin" for e in res.ended) == res.removed  # every cleared object, and only those
    with open(log, "rb") as f:
        (msg,) = [json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=["/objects/ended"])]
    assert msg["objects"] == res.ended


def test_the_bin_leaves_the_scene_and_its_observation_unchanged():
    a = build_scene("pile", 7)
    b = build_scene("pile", 7, bin=True)
    assert b.model.nbody == a.model.nbody + 1 and b.model.body(BIN_BODY) is not None
    for oa, ob in zip(a.objects, b.objects, strict=True):
        assert oa.body_id == ob.body_id
        np.testing.assert_array_equal(a.data.xpos[oa.body_id], b.data.xpos[ob.body_id])


def test_park_keeps_the_protocols_removal():
    res = run_round(RoundConfig(scene="single", planner="oracle", seed=1))
    assert res.ended == [] and res.removed == 1
