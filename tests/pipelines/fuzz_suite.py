"""Fuzzing the entry points: mutators, the runner's judgement, and a small campaign over every kind with zero
tracebacks, hangs, crashes and half-written files (``python -m pipelines.fuzz``, run in a fresh process)."""

from __future__ import annotations

import json
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

from pipelines.fuzzing import COMMANDS, FAILURES, KINDS, OUTCOMES, Case, classify, mutate
from pipelines.fuzzing import mutators as mu

ROOT = pathlib.Path(__file__).resolve().parents[2]
CASES_PER_KIND = 50  # about 0.1-0.2 s a case on one core: the five kinds take ~20 s with two workers
SEED = 0


def _env() -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["MUJOCO_GL"] = "egl"
    return env


# The runner forks: never from this process, whose threads (torch, Ray, grpc of earlier tests) may hold a lock
# at fork time and leave the child waiting on it for ever. A fresh interpreter runs the cases instead.
_JUDGE = """
import json, sys
from pipelines._cli import run_cli
from pipelines.fuzzing import Case, run_case
out = []
for c in json.load(sys.stdin):
    limit = c.pop("limit")
    r = run_case(Case(**c), run_cli, time_limit_s=limit)
    out.append({"outcome": r.outcome, "rc": r.rc, "stderr": r.stderr, "wall_s": r.wall_s, "leftovers": r.leftovers})
print(json.dumps(out))
"""


def judge(cases: list[Case], limit: float = 60.0, limits: dict[int, float] | None = None) -> list[dict]:
    """Run ``cases`` with :func:`pipelines.fuzzing.run_case` in a fresh interpreter; their outcomes, in order."""
    todo = [{**c.to_dict(), "limit": (limits or {}).get(i, limit)} for i, c in enumerate(cases)]
    r = subprocess.run([sys.executable, "-c", _JUDGE], input=json.dumps(todo), capture_output=True, text=True,
                       timeout=900, env=_env(), cwd=ROOT)
    assert r.returncode == 0 and r.stdout.strip(), r.stderr[-3000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


# -- mutators ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", sorted(mu.ALL))
def test_every_mutator_is_a_function_of_its_generator(name):
    data = (b'{"a": [1, 2.5, -3e4], "b": "text"}\nline two 7\n' * 20)
    a = mu.ALL[name](data, np.random.default_rng([1, 2]))
    b = mu.ALL[name](data, np.random.default_rng([1, 2]))
    assert a == b and isinstance(a[0], bytes) and a[1]
    outs = {mu.ALL[name](data, np.random.default_rng(s))[0] for s in range(8)}
    assert len(outs) > 1 and any(o != data for o in outs), name


def test_mutate_names_the_mutator_and_what_it_did():
    out, what = mutate(b"0123456789" * 10, np.random.default_rng(0), mu.BINARY)
    assert what.split(":")[0] in mu.BINARY and any(ch.isdigit() for ch in what)


def test_mcap_records_are_found_and_swapped(tmp_path):
    from pipelines.fuzzing.seeds import record_tiny_log, rewrite_unchunked

    log = tmp_path / "tiny.mcap"
    record_tiny_log(str(log))
    rewrite_unchunked(str(log), str(tmp_path / "plain.mcap"))
    raw = (tmp_path / "plain.mcap").read_bytes()
    spans = mu.mcap_record_spans(raw)
    assert len(spans) > 100 and spans[0][0] == 8 and sum(n for _, n, _ in spans) == len(raw) - 16
    out, what = mu.swap_records(raw, np.random.default_rng(3))
    assert out != raw and "record" in what


def test_json_values_are_replaced_at_any_depth():
    data = json.dumps({"model": {"base_width": 8, "arch": "ranet"}, "size": 224}).encode()
    seen = {mu.mutate_json_value(data, np.random.default_rng(s))[1].split(" = ")[0] for s in range(60)}
    assert any("model/base_width" in s for s in seen) and any(s.endswith(" size") for s in seen)


# -- the case table and the runner ---------------------------------------------------------------------------

@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_the_args_table_has_every_flag_of_each_parser(name):
    import importlib

    cmd = COMMANDS[name]
    parser = importlib.import_module(cmd.module).build_parser()
    real = {o for a in parser._actions for o in a.option_strings if o not in ("-h", "--help")}
    table = {f.name for f in cmd.flags}
    assert table == real, f"{cmd.module}: missing {sorted(real - table)}, unknown {sorted(table - real)}"


def _case(tmp_path, what: str, **kw) -> Case:
    d = tmp_path / what
    d.mkdir()
    return Case("args", 0, 0, "tests.pipelines.fuzz_targets", [what], f"target {what}", workdir=str(d), **kw)


TARGETS = [("ok", "success"), ("warn", "warning"), ("user", "user_error"), ("two-lines", "noisy_error"),
           ("c-noise", "noisy_error"), ("traceback", "traceback"), ("hang", "hang"), ("crash", "crash"),
           ("tmp", "half_written"), ("exit3", "bad_exit"), ("usage", "noisy_error")]


@pytest.fixture(scope="module")
def judged_targets(tmp_path_factory):
    d = tmp_path_factory.mktemp("targets")
    cases = [_case(d, what) for what, _ in TARGETS]
    # only the hang case needs a short limit; the others get room for a loaded machine
    res = judge(cases, limits={i: 3.0 for i, (what, _) in enumerate(TARGETS) if what == "hang"})
    return dict(zip((w for w, _ in TARGETS), res, strict=True))


@pytest.mark.parametrize("what, outcome", TARGETS)
def test_the_runner_judges_each_outcome(judged_targets, what, outcome):
    res = judged_targets[what]
    assert res["outcome"] == outcome, res
    if outcome == "hang":
        assert 3.0 <= res["wall_s"] < 10


def test_an_output_left_by_a_failed_command_is_half_written(tmp_path):
    case = _case(tmp_path, "user", outputs=[str(tmp_path / "user" / "out.json")])
    (tmp_path / "user" / "out.json").write_text("{")
    assert classify(case, 2, False, None, "error: x\n", ["out.json"]) == "half_written"
    assert classify(case, 1, False, None, "", []) == "bad_exit"
    assert classify(Case("mcap", 0, 0, "m", [], "", exit_1_ok=True), 1, False, None, "", []) == "mismatch"


# -- a campaign over every kind ------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzz")
    out = d / "fuzz.json"
    r = subprocess.run([sys.executable, "-m", "pipelines.fuzz", "--kind", "all", "--cases", str(CASES_PER_KIND),
                        "--seed", str(SEED), "--json", str(out), "--workers", "2", "--no-progress",
                        "--keep-failures", str(d / "failures")],
                       capture_output=True, text=True, timeout=900, env=_env(), cwd=ROOT)
    assert out.is_file(), r.stderr[-3000:]
    return json.loads(out.read_text()), r


@pytest.mark.parametrize("kind", KINDS)
def test_fuzzed_inputs_never_give_a_traceback_a_hang_or_a_half_written_file(campaign, kind):
    report, _ = campaign
    k = report["kinds"][kind]
    assert k["cases"] == CASES_PER_KIND and sum(k["outcomes"].values()) == CASES_PER_KIND
    bad = {o: k["outcomes"][o] for o in FAILURES if k["outcomes"][o]}
    assert not bad, json.dumps({"failed": bad, "signatures": k["failure_signatures"],
                                "first": k["first_failures"][:2]}, indent=1)[:6000]


@pytest.mark.parametrize("kind", KINDS)
def test_each_kind_reaches_both_valid_runs_and_user_errors(campaign, kind):
    k = campaign[0]["kinds"][kind]["outcomes"]
    assert k["success"] + k["warning"] + k["mismatch"] > 0 and k["user_error"] > 0, k


def test_the_report_is_complete_and_names_no_absolute_path(campaign):
    report, r = campaign
    assert set(report["totals"]) == set(OUTCOMES) and report["failed"] == sum(report["totals"][o] for o in FAILURES)
    assert r.returncode == (1 if report["failed"] else 0), r.stderr[-2000:]
    text = json.dumps(report)
    for prefix in ('"/home/', '"/work/', '"/tmp/', '"/root/'):
        assert prefix not in text
    assert "| all |" in r.stdout


def test_one_case_is_reproduced_by_its_seed_and_index(campaign, tmp_path):
    report, _ = campaign
    seeds = tmp_path / "seeds"
    runs = []
    for _ in range(2):
        r = subprocess.run([sys.executable, "-m", "pipelines.fuzz", "--kind", "checkpoint", "--seed", str(SEED),
                            "--case", "3", "--seeds", str(seeds)], capture_output=True, text=True, timeout=300,
                           env=_env(), cwd=ROOT)
        lines = r.stdout.splitlines()
        assert lines and lines[0].startswith("checkpoint#3: "), r.stdout + r.stderr[-2000:]
        runs.append((lines[0].split(" (")[0], [ln for ln in lines if ln.strip().startswith("mutation:")]))
    assert runs[0] == runs[1] and runs[0][1], runs


# -- what the campaign found, pinned (each was a traceback, a hang or a second stderr line) ------------------

def _seed_inputs(tmp_path_factory):
    from pipelines.fuzzing import prepare_seeds

    return prepare_seeds(str(tmp_path_factory.mktemp("seeds") / "s"))


@pytest.fixture(scope="module")
def seeds(tmp_path_factory):
    return _seed_inputs(tmp_path_factory)


def test_label_files_that_are_not_text_or_numbers_name_the_file_and_line(tmp_path):
    from ranet.data import read_cornell_grasps, read_jacquard_grasps
    from ranet.errors import RanetError

    p = tmp_path / "g.txt"
    p.write_bytes(b"10;20;30;40;5\n\xb1\xff;1;2;3;4\n")
    with pytest.raises(RanetError, match=r"g\.txt: not a text file"):
        read_jacquard_grasps(str(p))
    p.write_text("10;20;inf;40;5\n")
    with pytest.raises(RanetError, match=r"g\.txt:1: expected finite"):
        read_jacquard_grasps(str(p))
    p.write_text("1 2\n3 4\n1,5 6\n7 8\n")
    with pytest.raises(RanetError, match=r"g\.txt:3: expected 'x y'"):
        read_cornell_grasps(str(p))


def test_a_corrupt_image_is_one_error_with_the_decoder_message_and_nothing_else(tmp_path, capfd, seeds):
    from ranet.data import read_rgb
    from ranet.errors import RanetError

    data = bytearray(open(seeds.path("image", "rgb.png"), "rb").read())
    data[4000:7000] = bytes(3000)
    (tmp_path / "bad.png").write_bytes(bytes(data))
    with pytest.raises(RanetError, match=r"cannot read image .*bad\.png.*: \S") as e:
        read_rgb(str(tmp_path / "bad.png"))
    assert "\n" not in str(e.value)
    assert capfd.readouterr().err == ""


@pytest.mark.parametrize("key, value, needle", [
    ("model/base_width", 2**63, "base_width"), ("normalization/size", "", "size"),
    ("normalization/depth_scale_m", [], "depth_scale_m"), ("normalization/input", "rgb", "channels"),
])
def test_checkpoint_configs_with_odd_values_are_one_error_naming_the_file(tmp_path, seeds, key, value, needle):
    import shutil

    from ranet.checkpoint import load_checkpoint
    from ranet.errors import RanetError

    ck = tmp_path / "ck"
    shutil.copytree(seeds.path("checkpoint"), ck)
    cfg = json.loads((ck / "config.json").read_text())
    a, b = key.split("/")
    cfg[a][b] = value
    (ck / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(RanetError, match=rf"config\.json.*{needle}"):
        load_checkpoint(str(ck))


def test_a_mesh_with_a_stray_vertex_is_refused_before_mujoco_sees_it(tmp_path):
    from pipelines.fuzzing.seeds import box_mesh, write_obj
    from scenes.errors import SceneError
    from scenes.objects import load_mesh_objects

    v, f = box_mesh()
    v[6, 1] = 1.4e12
    write_obj(str(tmp_path / "spike.obj"), v, f)
    with pytest.raises(SceneError, match=r"spike\.obj is .* m long"):
        load_mesh_objects(tmp_path)


def test_a_corrupt_model_attachment_is_caught_by_its_crc(tmp_path, seeds):
    from pipelines.recording import LogError, read_log

    raw = bytearray(open(seeds.path("mcap", "tiny_unchunked.mcap"), "rb").read())
    off = next(o for o, n, op in mu.mcap_record_spans(bytes(raw)) if op == 0x09)  # model.mjb comes first
    raw[off + 200] ^= 0x55
    (tmp_path / "bad.mcap").write_bytes(bytes(raw))
    log = read_log(str(tmp_path / "bad.mcap"))
    assert "model.mjb" in log.corrupt_attachments
    with pytest.raises(LogError, match="model.mjb attachment is corrupt"):
        log.load_model()


def _cut_log(seeds, path) -> str:
    """A log cut right after its model attachment: it replays nothing (no initial state)."""
    raw = open(seeds.path("mcap", "tiny_unchunked.mcap"), "rb").read()
    off, n, _ = next(s for s in mu.mcap_record_spans(raw) if s[2] == 0x09)  # the model, before the initial state
    path.write_bytes(raw[:off + n])
    return str(path)


def _no_signature_log(seeds, path) -> str:
    from pipelines.fuzzing.seeds import rewrite_unchunked

    def drop_sig(name, content):
        return {k: v for k, v in content.items() if k != "full_state_sig"} if name == "replay" else content

    rewrite_unchunked(seeds.path("mcap", "tiny.mcap"), str(path), metadata=drop_sig)
    return str(path)


PINNED = {  # id: (module, argv with {tiny} {cut} {nosig} {out}, what stderr names); each was a failure before
    "fps-inf": ("pipelines.replay", ["{tiny}", "--video", "{out}/v.mp4", "--fps", "inf"], "--fps"),  # endless loop
    "video-dir": ("pipelines.replay", ["{tiny}", "--video", "{out}"], "is a folder"),  # OpenCV's lines + error
    "png-ext": ("pipelines.replay", ["{tiny}", "--frame-png", "{out}/f.txt"], ".png"),  # cv2.error traceback
    "no-initial-state": ("pipelines.replay", ["{cut}", "--video", "{out}/v.mp4"], "initial state"),  # left v.mp4
    "no-signature": ("pipelines.replay", ["{nosig}", "--verify"], "full_state_sig"),  # KeyError traceback
    "planner-str": ("pipelines.pick", ["--planner", "os:sep", "--scene", "single", "--no-log"], "not a factory"),
    "planner-args": ("pipelines.pick", ["--planner", "os:getcwd", "--scene", "single", "--no-log"], "one argument"),
    "planner-dot": ("pipelines.pick", ["--planner", ".:x", "--scene", "single", "--no-log"], "not a module path"),
    "pick-seed": ("pipelines.pick", ["--seed", "-1", "--scene", "single", "--no-log"], "--seed"),
    "dataset-seed": ("pipelines.make_dataset", ["--out", "{out}/ds", "--seed", "-5", "--scenes", "1"], "--seed"),
    "train-size": ("pipelines.train", ["--dataset", "{out}", "--out", "{out}/run", "--size", "0"], "size"),
}


@pytest.fixture(scope="module")
def judged_pinned(tmp_path_factory, seeds):
    d = tmp_path_factory.mktemp("pinned")
    logs = {"tiny": seeds.path("mcap", "tiny.mcap"), "cut": _cut_log(seeds, d / "cut.mcap"),
            "nosig": _no_signature_log(seeds, d / "nosig.mcap")}
    cases = []
    for name, (module, args, _) in PINNED.items():
        (d / name / "out").mkdir(parents=True)
        fill = {**logs, "out": str(d / name / "out")}
        argv = [a.format(**fill) for a in args]
        outputs = [a for a in argv if a.endswith((".mp4", ".png", ".txt"))]
        cases.append(Case("args", 0, 0, module, argv, name, workdir=str(d / name), outputs=outputs))
    return dict(zip(PINNED, judge(cases), strict=True)), d


@pytest.mark.parametrize("name", sorted(PINNED))
def test_mistakes_the_campaign_found_are_one_line_and_leave_nothing(judged_pinned, name):
    results, d = judged_pinned
    res = results[name]
    assert res["outcome"] == "user_error" and PINNED[name][2] in res["stderr"], res
    assert not any((d / name / "out").iterdir()), sorted((d / name / "out").iterdir())
