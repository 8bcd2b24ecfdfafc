"""The protocol grid (scene x planner x depth noise): outputs, relative paths, resume, gaps, bad names, CLI."""

import hashlib
import json

import pytest

from pipelines import protocol_grid
from pipelines.common import files
from pipelines.study import StudyError
from pipelines.study import grid as g


def _tiny(out, **kw) -> g.GridConfig:
    base = {"scenes": ("single",), "planners": ("oracle", "naive"), "depth_noise": ("none",), "rounds": 2,
            "seed_blocks": 2, "seed": 80, "objects": None}
    return g.GridConfig(out=str(out), **(base | kw))


def _digests(out) -> dict:
    return {p.parent.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in out.glob("*/episodes.jsonl")}


def test_tiny_grid_writes_its_tables_with_relative_paths_and_resumes_without_running(tmp_path, monkeypatch):
    monkeypatch.setattr(files, "REPO_ROOT", str(tmp_path))  # the "repository" that paths are relative to
    out = tmp_path / "runs" / "grid"
    events: dict[str, list] = {"start": [], "round": [], "cell": []}
    grid = g.run_grid(_tiny(out), on_cell=lambda rec, _s: events["cell"].append(rec["cell"]),
                      on_round=lambda cell, ep, _f: events["round"].append((cell, ep["seed"])),
                      on_start=lambda total, done: events["start"].append((total, done)))
    assert events["start"] == [(8, 0)] and len(events["round"]) == 8
    assert events["cell"] == ["single_oracle_none", "single_naive_none"]
    saved = json.loads((out / g.GRID_JSON).read_text())
    assert saved == json.loads(json.dumps(grid)) and saved["pending"] == []
    assert len(saved["cells"]) == 2 and saved["seeds"] == "80..83" and saved["blocks"] == ["80..81", "82..83"]
    oracle = saved["cells"][0]
    assert oracle["folder"] == "runs/grid/single_oracle_none" and oracle["seeds"] == "80..83"
    assert oracle["command"] == ("python -m pipelines.evaluate --scene single --planner oracle --depth-noise none "
                                 "--seed 80 --rounds 2 --seed-blocks 2 --workers 1 --out runs/grid/single_oracle_none "
                                 "--resume")
    assert saved["command"].startswith("python -m pipelines.protocol_grid --out runs/grid --scenes single --planners "
                                       "oracle,naive --depth-noise none --rounds 2 --seed-blocks 2 --seed 80")
    for rec in saved["cells"]:
        summary = json.loads((out / rec["cell"] / "summary.json").read_text())
        assert rec["rounds"] == 4 and rec["attempts"] == summary["attempts"] and len(rec["blocks"]) == 2
        for key in ("grasp_success_ci95", "declutter_ci95", "block_mean_std", "failure_reasons",
                    "no_feasible_grasp_stops"):
            assert rec[key] == summary[key]
        assert rec["gap_to_sim_oracle"] is None  # no sim-oracle cell in this grid
    md = (out / g.GRID_MD).read_text()
    rows = [x for x in md.splitlines() if x.startswith("| oracle |") or x.startswith("| naive |")]
    assert "## single" in md and len(rows) == 2 and "Published simulated figures" in md and "EdgeGraspNet" in md
    assert str(tmp_path) not in md and str(tmp_path) not in (out / g.GRID_JSON).read_text()
    assert (out / g.GRID_PNG).read_bytes().startswith(b"\x89PNG\r\n\x1a\n")
    # the same call again: every round is read back, none is run, the episode files stay as they are
    before, events["round"], events["start"] = _digests(out), [], []
    again = g.run_grid(_tiny(out), on_round=lambda cell, ep, _f: events["round"].append(cell),
                       on_start=lambda total, done: events["start"].append((total, done)))
    assert events["round"] == [] and events["start"] == [(8, 8)] and _digests(out) == before
    figures = ("attempts", "successes", "grasp_success_ci95", "declutter_ci95", "block_mean_std", "blocks")
    assert [{k: c[k] for k in figures} for c in again["cells"]] == [{k: c[k] for k in figures} for c in grid["cells"]]
    # a cell folder of other round options is refused before anything runs
    with pytest.raises(StudyError, match="holds rounds of other options"):
        g.run_grid(_tiny(out, objects=2))
    assert _digests(out) == before


def test_gap_to_the_sim_oracle_of_the_same_scene_and_noise():
    def rec(planner, noise, gsr, dr):
        return {"scene": "pile", "planner": planner, "depth_noise": noise, "grasp_success_rate": gsr,
                "declutter_rate": dr}

    records = [rec("ranet", "none", 0.80, 0.70), rec("sim-oracle", "none", 0.95, 0.90),
               rec("ranet", "gaussian", 0.75, 0.60)]
    g.add_gaps(records)
    assert records[0]["gap_to_sim_oracle"] == pytest.approx({"grasp_success_points": -15.0,
                                                             "declutter_points": -20.0})
    assert records[1]["gap_to_sim_oracle"] is None and records[2]["gap_to_sim_oracle"] is None


@pytest.mark.parametrize("kw, needle", [
    ({"scenes": ("single", "kitchen")}, "unknown scene 'kitchen' in --scenes; valid scenes: clutter, packed, pile, "
                                        "single"),
    ({"planners": ("magic",)}, "unknown planner 'magic' in --planners; valid planners: ranet, ranet-raw, "
                               "ranet-dense, oracle, sim-oracle, ranet-lookahead, naive"),
    ({"depth_noise": ("fog",)}, "unknown depth noise 'fog' in --depth-noise; valid depth noise: none, gaussian, "
                                "stereo"),
    ({"scenes": ()}, "--scenes is empty; valid scenes:"),
    ({"rounds": 0}, "--rounds must be an integer >= 1, got 0"),
    ({"seed_blocks": 0}, "--seed-blocks must be an integer >= 1, got 0"),
    ({"objects": 0}, "--objects must be a positive integer, got 0"),
])
def test_bad_grid_options_name_the_value_and_the_choices_before_anything_runs(tmp_path, kw, needle):
    with pytest.raises(StudyError) as exc:
        _tiny(tmp_path / "out", **kw)
    assert needle in str(exc.value)
    assert not (tmp_path / "out").exists()


def test_lists_are_parsed_and_deduplicated():
    cfg = _tiny("x", scenes="single, pile,single", planners=["oracle"])
    assert cfg.scenes == ("single", "pile") and cfg.planners == ("oracle",)
    assert [c.name for c in g.grid_cells(cfg)] == ["single_oracle_none", "pile_oracle_none"]


def test_protocol_grid_cli_with_a_bad_scene_exits_2_with_one_line(tmp_path, capsys):
    rc = protocol_grid.run_cli(protocol_grid.main, ["--out", str(tmp_path / "out"), "--scenes", "single,kitchen",
                                            "--planners", "oracle", "--depth-noise", "none"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "valid scenes: clutter, packed, pile, single" in err[0]
    assert not (tmp_path / "out").exists()
    args = protocol_grid.build_parser().parse_args(["--out", "x"])
    assert (args.scenes, args.planners, args.depth_noise) == (("pile", "packed"), ("ranet-dense", "sim-oracle"),
                                                              ("none", "gaussian"))
    assert (args.rounds, args.seed_blocks, args.seed, args.objects) == (100, 5, g.DEFAULT_SEED, 5)
