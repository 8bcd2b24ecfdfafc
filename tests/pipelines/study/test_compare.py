"""pipelines.compare: tiny schedule, 2 variants on a 6-scene dataset; outputs written, second call resumes."""

import json
import math
import os

import pytest

from pipelines import compare as compare_cli
from pipelines import study as cmp
from pipelines._cli import run_cli
from pipelines.make_dataset import DatasetConfig, make_dataset
from pipelines.study import StudyError as PipelineError


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim6")
    make_dataset(DatasetConfig(out=str(out), scenes=6, seed=0, objects_per_scene=1, centres=3, angles=4, retests=0))
    return str(out)


def _mtimes(out) -> dict:
    runs = os.path.join(out, "runs")
    return {r: os.stat(os.path.join(runs, r, "model.safetensors")).st_mtime_ns for r in sorted(os.listdir(runs))
            if r != cmp.SHIPPED}


def test_tiny_compare_writes_tables_and_plots_then_resumes(dataset, tmp_path):
    cfg = cmp.CompareConfig(dataset=dataset, out=str(tmp_path / "results"), schedule="tiny",
                            variants=["ranet_rgbd", "ggcnn2"], progress=False)
    first = cmp.compare(cfg)
    out = cfg.out
    for name in (cmp.RESULTS_MD, cmp.RESULTS_JSON, cmp.PLOT_LATENCY, cmp.PLOT_CLOSED_LOOP):
        assert os.path.getsize(os.path.join(out, name)) > 0, name
    # ranet_rgbd with 2 seeds (the spread) + ggcnn2; hc_mac_ca is the same config, so trained once.
    assert sorted(first["counts"]["trained"]) == ["ggcnn2_seed0", "ranet_rgbd_seed0", "ranet_rgbd_seed1"]
    assert first["variants"]["hc_mac_ca"] == first["variants"]["ranet_rgbd"]
    run = first["runs"]["ranet_rgbd_seed0"]["scores"]
    assert 0 <= run["heldout"]["accuracy"] <= 1 and run["heldout"]["images"] >= 1
    assert 0 <= run["single"]["grasp_success_rate"] <= 1 and 0 <= run["clutter"]["declutter_rate"] <= 1
    assert run["latency"]["bf16_ms"] > 0 and run["latency"]["fp32_ms"] > 0
    md = open(os.path.join(out, cmp.RESULTS_MD)).read()
    assert "tiny schedule" in md and "What to conclude" in md and "RANET > GG-CNN-like" in md
    assert "python -m pipelines.evaluate --scene single" in md and "published, Cornell" in md
    assert len(first["spread"]["rectangle metric, held-out"]["values"]) == 2

    before = _mtimes(out)
    second = cmp.compare(cfg)
    assert second["counts"]["trained"] == [] and second["counts"]["resumed"] == []
    assert sorted(second["counts"]["cached_runs"]) == sorted(before)
    assert second["counts"]["scores_computed"] == 0 and second["counts"]["scores_cached"] > 0
    assert _mtimes(out) == before
    saved = json.load(open(os.path.join(out, cmp.RESULTS_JSON)))
    assert saved["runs"]["ggcnn2_seed0"]["scores"] == first["runs"]["ggcnn2_seed0"]["scores"]


def test_user_mistakes_are_one_line_errors(tmp_path, capsys):
    with pytest.raises(PipelineError, match="unknown variant"):
        cmp.CompareConfig(dataset=str(tmp_path), variants=["nope"])
    with pytest.raises(PipelineError, match="unknown schedule"):
        cmp.CompareConfig(dataset=str(tmp_path), schedule="slow")
    rc = run_cli(compare_cli.main, ["--dataset", str(tmp_path / "missing"), "--out", str(tmp_path / "o"), "--schedule",
                            "tiny"])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "does not exist" in err
    rc = run_cli(compare_cli.main, ["--dataset", str(tmp_path), "--out", str(tmp_path / "o"), "--seeds", "0,x"])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "--seeds" in err
    with pytest.raises(PipelineError, match="distinct"):
        cmp.CompareConfig(dataset=str(tmp_path), seeds=(1, 1))


def _results(scores: dict[str, tuple[float, float]], seeds=(0, 1)) -> dict:
    """A results dict with only held-out scores: variant -> (accuracy at seed 0, accuracy at seed 1 or nan)."""
    res = {"seeds": list(seeds), "variants": {}, "runs": {}}
    for variant, accs in scores.items():
        for seed, acc in zip(seeds, accs, strict=False):
            name = f"{variant}_seed{seed}"
            res["variants"].setdefault(variant, {})[str(seed)] = name
            res["runs"][name] = {"scores": {"heldout": {"accuracy": acc, "images": 600}}}
    return res


def test_conclusions_weigh_differences_against_seed_range_and_sampling_error():
    # full row 0.90 / 0.91 (range 1 point); 2 SE of 0.90 vs 0.80 at 600 images each is ~4 points.
    res = _results({"ranet_rgbd": (0.90, 0.91), "ggcnn2": (0.80,), "grconvnet": (0.89,), "ranet_rgb": (0.95,)})
    by_claim = {c["claim"]: c for c in cmp.conclusions(res)}
    assert by_claim["RANET > GG-CNN-like"]["verdict"] == "holds"
    assert by_claim["RANET > GG-CNN-like"]["deltas"] == pytest.approx([0.10])
    pa, pb = 541 / 602, 481 / 602  # (k + 1) / (n + 2) of 540 / 600 and 480 / 600
    assert by_claim["RANET > GG-CNN-like"]["margins"][0] == pytest.approx(
        2 * (pa * (1 - pa) / 600 + pb * (1 - pb) / 600) ** 0.5)
    assert by_claim["RANET > GR-ConvNet-like"]["verdict"] == "not resolved"  # +1 point, within both margins
    assert by_claim["RGB-D > RGB"]["verdict"] == "does not hold (reversed)"
    assert "HC helps" not in by_claim  # no ablation rows: no claim made
    # a wide seed range swamps the same 10-point difference
    wide = cmp.conclusions(_results({"ranet_rgbd": (0.90, 0.70), "ggcnn2": (0.80,)}))
    assert wide[0]["verdict"] == "not resolved" and wide[0]["margins"][0] == pytest.approx(0.20)


def test_correlations_between_rectangle_metric_and_closed_loop():
    runs = {f"r{i}": {"scores": {"heldout": {"accuracy": acc}, "single": {"grasp_success_rate": 1.0},
                                 "clutter": {"declutter_rate": dec, "grasp_success_rate": 1 - dec}}}
            for i, (acc, dec) in enumerate([(0.7, 0.5), (0.8, 0.6), (0.9, 0.9)])}
    r = cmp.correlations({"runs": runs})
    assert r["closed-loop declutter, clutter"]["pearson_r"] == pytest.approx(0.9607689, abs=1e-6)
    assert r["closed-loop grasp success, clutter"]["pearson_r"] == pytest.approx(-0.9607689, abs=1e-6)
    assert math.isnan(r["closed-loop grasp success, single"]["pearson_r"])  # constant: no correlation defined
    assert r["closed-loop declutter, single"]["runs"] == 0


def test_protocol_columns_per_row_pile_for_all_packed_for_main_rows_noise_also_for_modality_rows():
    loops = {lp.stage: lp for lp in cmp.SCHEDULES["protocol"].closed_loop}
    pile, packed, noise = loops["pile_heldout"], loops["packed_heldout"], loops["pile_heldout_noise"]
    cases = [(["ranet_rgbd", "hc_mac_ca"], 0, True, True), (["grconvnet"], 0, True, True),
             (["ranet_d"], 0, False, True), (["ranet_rgb"], 0, False, True), (["ca_only"], 0, False, False),
             (["ranet_rgbd", "hc_mac_ca"], 1, False, False), ([cmp.SHIPPED], 0, False, False)]
    for variants, seed, want_packed, want_noise in cases:
        assert pile.applies_to(variants, seed, 0)
        assert packed.applies_to(variants, seed, 0) == want_packed, variants
        assert noise.applies_to(variants, seed, 0) == want_noise, variants


def test_protocol_schedule_on_a_family_split_with_the_shipped_row_and_report_only(tmp_path):
    """The protocol's shape at plumbing size: train on the seen side of a family split, score the held-out
    side (family-wise) and a fresh seen-family set (image-wise); the pile column for every row (shipped
    weights included), packed and depth noise for the main rows only; every closed-loop cell with its interval;
    the paper's tables beside ours; --report-only tabulates what is on disk and names what is missing."""
    fam = tmp_path / "fam"
    for side, families, n, seed in (("seen", "seen", 3, 0), ("held_out", "held-out", 2, 7)):
        make_dataset(DatasetConfig(out=str(fam / side), scenes=n, seed=seed, objects_per_scene=2, min_objects=1,
                                   scene_types="pile", families=families, centres=1, angles=2, retests=0))
    fresh = tmp_path / "fresh"
    make_dataset(DatasetConfig(out=str(fresh), scenes=2, seed=11, objects_per_scene=2, min_objects=1,
                               scene_types="pile", families="seen", centres=1, angles=2, retests=0))
    out = str(tmp_path / "results")
    cfg = cmp.CompareConfig(dataset=str(fam), out=out, schedule="tiny-protocol", split="family",
                            fresh_dataset=str(fresh), variants=["ranet_rgbd", "ggcnn2"], seeds=(0,), progress=False)
    res = cmp.compare(cfg)
    assert list(res["runs"])[0] == cmp.SHIPPED  # nothing to train: scored first
    assert sorted(res["counts"]["trained"]) == ["ggcnn2_seed0", "ranet_rgbd_seed0"]
    stages = {name: set(r["scores"]) for name, r in res["runs"].items()}
    assert stages[cmp.SHIPPED] == {"heldout", "fresh", "pile_heldout", "latency"}
    for name in ("ranet_rgbd_seed0", "ggcnn2_seed0"):
        assert {"pile_heldout", "packed_heldout", "pile_heldout_noise"} <= stages[name]
        assert res["runs"][name]["checkpoint"].endswith("last.safetensors")  # the family split is the test set
    ranet = res["runs"]["ranet_rgbd_seed0"]["scores"]
    assert ranet["heldout"]["split"] == "family" and ranet["heldout"]["images"] == 2
    assert ranet["fresh"]["images"] == 2
    noise = ranet["pile_heldout_noise"]
    assert noise["depth_noise"] == "gaussian" and noise["families"] == "held-out" and noise["rounds"] == 1
    lo, hi = noise["declutter_ci95"]
    assert 0 <= lo <= noise["declutter_rate"] <= hi <= 1
    assert "--families held-out --objects 2 --runtime torch_fp32 --depth-noise gaussian" in noise["command"]
    md = open(os.path.join(out, cmp.RESULTS_MD)).read()
    assert "rect. family-wise (held-out families) %" in md and "rect. image-wise (fresh scenes, seen families) %" in md
    assert "pile, held-out: grasp success % [95 % CI]" in md and "Table 1: 98.9" in md
    assert "Cornell and Jacquard, not this benchmark" in md and "shipped weights" in md
    assert os.path.getsize(os.path.join(out, cmp.TRAINING_CURVES)) > 0
    # paths inside the repository are written relative to it (the shipped weights; tmp_path lies outside)
    assert res["runs"][cmp.SHIPPED]["checkpoint"] == "ranet/weights/ranet_rgbd.safetensors"
    assert "--checkpoint ranet/weights/ranet_rgbd.safetensors" in res["runs"][cmp.SHIPPED]["scores"]["pile_heldout"][
        "command"]

    again = cmp.compare(cmp.CompareConfig(dataset=str(fam), out=out, schedule="tiny-protocol", split="family",
                                          fresh_dataset=str(fresh), variants=["ranet_rgbd", "ggcnn2"], seeds=(0, 1),
                                          report_only=True, progress=False))
    assert again["counts"]["missing"] == ["ranet_rgbd_seed1"] and again["counts"]["scores_computed"] == 0
    assert again["runs"]["ggcnn2_seed0"]["scores"] == res["runs"]["ggcnn2_seed0"]["scores"]
    assert "Not yet trained" in open(os.path.join(out, cmp.RESULTS_MD)).read()
    assert not os.path.exists(os.path.join(out, "runs", "ranet_rgbd_seed1"))
