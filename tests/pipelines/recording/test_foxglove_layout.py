"""docs/foxglove/ranet_round.json: a well-formed Foxglove layout whose every topic is in a real round's log."""

import json
import os
import pathlib
import re

import pytest

from pipelines.recording import read_log
from ranet.checkpoint import DEFAULT_CHECKPOINT

LAYOUT = pathlib.Path(__file__).resolve().parents[3] / "docs" / "foxglove" / "ranet_round.json"
PANEL_TYPES = {"Image", "3D", "Plot", "StateTransitions", "RawMessages"}
_PATH = re.compile(r"^(/[A-Za-z0-9_/]+)(.*)$")  # a message path: the topic, then .field[index]...


def _panel_ids(tree) -> list[str]:
    if isinstance(tree, str):
        return [tree]
    assert set(tree) >= {"first", "second", "direction"} and tree["direction"] in ("row", "column"), tree
    return _panel_ids(tree["first"]) + _panel_ids(tree["second"])


def layout_topics(layout: dict) -> dict[str, set[str]]:
    """topic -> the message paths (or '' for a whole topic) the layout's panels read."""
    out: dict[str, set[str]] = {}

    def add(path: str):
        m = _PATH.match(path)
        assert m, path
        out.setdefault(m.group(1), set()).add(m.group(2))

    for cfg in layout["configById"].values():
        mode = cfg.get("imageMode", {})
        for key in ("imageTopic", "calibrationTopic"):
            if key in mode:
                add(mode[key])
        for topic in list(mode.get("annotations", {})) + list(cfg.get("topics", {})):
            add(topic)
        if "topicPath" in cfg:
            add(cfg["topicPath"])
        for p in cfg.get("paths", []):
            add(p["value"])
    return out


def test_layout_is_a_foxglove_layout():
    layout = json.loads(LAYOUT.read_text())
    assert set(layout) >= {"configById", "layout", "globalVariables", "userNodes", "playbackConfig"}
    ids = _panel_ids(layout["layout"])
    assert sorted(ids) == sorted(layout["configById"]) and len(set(ids)) == len(ids)
    assert {i.split("!")[0] for i in ids} == PANEL_TYPES
    topics = layout_topics(layout)
    needed = {"/camera/rgb", "/grasps/candidates", "/camera/depth", "/ranet/quality", "/tf", "/grasp/chosen",
              "/joint_states", "/events"}
    assert needed <= set(topics)
    rgb = layout["configById"]["Image!rgb"]["imageMode"]
    assert rgb["imageTopic"] == "/camera/rgb" and rgb["annotations"]["/grasps/candidates"]["visible"]


@pytest.fixture(scope="module")
def round_log(tmp_path_factory):
    if not os.path.isfile(DEFAULT_CHECKPOINT):
        pytest.skip("no shipped RANET checkpoint (the quality map needs the network planner)")
    from pipelines.picking import RoundConfig, run_round

    path = tmp_path_factory.mktemp("layout") / "round.mcap"
    run_round(RoundConfig(scene="single", planner="ranet", seed=0), log_path=str(path))
    return read_log(path)


def test_every_topic_of_the_layout_is_in_a_real_round(round_log):
    topics = layout_topics(json.loads(LAYOUT.read_text()))
    missing = {t for t in topics if round_log.topics.get(t, 0) == 0}
    assert not missing, f"topics of the layout not in the log: {sorted(missing)}; log has {sorted(round_log.topics)}"
    # the plotted joints exist, and the event fields the panels show are in every event
    with open(round_log.path, "rb") as f:
        from mcap.reader import make_reader

        names = next(json.loads(m.data)["names"] for _, _, m in make_reader(f).iter_messages(topics=["/joint_states"]))
    for path in topics["/joint_states"]:
        m = re.fullmatch(r"\.positions\[(\d+)\]", path)
        assert m and int(m.group(1)) < len(names), path
    for path in topics["/events"] - {""}:
        field = path.lstrip(".")
        assert round_log.events and all(field in ev for ev in round_log.events), path
