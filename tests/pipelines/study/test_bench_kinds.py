"""docs/bench.json keeps the last full run of every CPU kind; ``bench`` prints them side by side."""

from pipelines.study.bench_suite import by_cpu_kind, format_kinds


def _run(kind, default, ms, quick=False):
    ranet_ms = {"torch_fp32": 90.0, default: ms}
    return {"quick": quick, "cpu_kind": kind, "ranet_ms": ranet_ms, "ranet_best_runtime": default,
            "ranet_best_ms": ms, "default_runtime": {"name": default, "precision": "fp32", "median_ms": ms},
            "default_runtime_ratio": 1.0, "frame_to_grasps_ms": ms + 3, "frame_to_grasps": {"runtime": default},
            "clutter_round_s": 4.0}


def test_a_run_adds_its_kind_and_keeps_the_others():
    amx = {**_run("amx", "openvino_bf16", 4.7), "by_cpu_kind": {}}
    amx["by_cpu_kind"] = by_cpu_kind(None, amx)
    avx = _run("avx512", "openvino", 36.0)
    kinds = by_cpu_kind(amx, avx)
    assert set(kinds) == {"amx", "avx512"} and kinds["amx"]["ranet_best_ms"] == 4.7
    assert "by_cpu_kind" not in kinds["avx512"]
    again = by_cpu_kind({**avx, "by_cpu_kind": kinds}, _run("avx512", "openvino", 30.0))
    assert again["avx512"]["ranet_best_ms"] == 30.0 and again["amx"]["ranet_best_ms"] == 4.7
    assert "avx512" not in by_cpu_kind(None, _run("avx512", "openvino", 1.0, quick=True))  # smoke runs: not kept


def test_a_file_from_before_provenance_is_filed_under_amx_with_todays_default():
    old = {"ranet_ms": {"torch_bf16": 9.0, "openvino_bf16": 4.4, "openvino": 30.0}, "ranet_best_ms": 4.4,
           "ranet_best_runtime": "openvino_bf16"}
    kinds = by_cpu_kind(old, _run("avx512", "openvino", 36.0))
    assert kinds["amx"]["default_runtime"]["name"] == "openvino_bf16" and kinds["amx"]["default_runtime_ratio"] == 1


def test_the_table_has_a_column_per_kind_and_says_what_was_not_measured():
    kinds = {"amx": _run("amx", "openvino_bf16", 4.7), "avx512": _run("avx512", "openvino", 36.0)}
    del kinds["amx"]["clutter_round_s"]
    table = format_kinds(kinds).splitlines()
    assert table[0].split() == ["CPU", "kind", "amx", "avx512"]
    assert any("openvino_bf16 4.7 ms" in row and "openvino 36.0 ms" in row for row in table)
    assert any(row.startswith("clutter round wall") and "not measured" in row for row in table)
