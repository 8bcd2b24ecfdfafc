"""The two layers of ``pipelines``: library sub-packages (no CLI, no argparse, no print) and thin entry points."""

import ast
import importlib
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2] / "pipelines"
SUBPACKAGES = ("picking", "recording", "batch", "dataset", "study", "common", "fuzzing", "envs")
LIBRARY_FILES = sorted(p for sub in SUBPACKAGES for p in (ROOT / sub).rglob("*.py"))  # picking/planners/ too
ENTRY_POINTS = sorted(p for p in ROOT.glob("*.py") if not p.name.startswith("_") and p.name != "errors.py")


def _tree(path: pathlib.Path) -> ast.AST:
    return ast.parse(path.read_text(), filename=str(path))


@pytest.mark.parametrize("path", LIBRARY_FILES, ids=lambda p: str(p.relative_to(ROOT)))
def test_library_modules_never_import_the_cli_parse_or_print(path):
    for node in ast.walk(_tree(path)):
        if isinstance(node, ast.ImportFrom):
            assert node.module not in ("pipelines._cli", "argparse") and not (
                node.module == "pipelines" and any(a.name == "_cli" for a in node.names)), (path, node.module)
        elif isinstance(node, ast.Import):
            assert all(a.name not in ("pipelines._cli", "argparse") for a in node.names), path
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
            assert node.func.id != "print", f"{path}:{node.lineno} prints"


@pytest.mark.parametrize("path", ENTRY_POINTS, ids=lambda p: p.name)
def test_entry_points_are_thin(path):
    assert len(path.read_text().splitlines()) <= 200, path


@pytest.mark.parametrize("path", ENTRY_POINTS, ids=lambda p: p.name)
def test_entry_points_parse_with_the_one_cli_parser(path):
    # pipelines._cli.ArgumentParser (usage errors: one line, exit 2 under run_cli), never their own or plain argparse
    for node in ast.walk(_tree(path)):
        if isinstance(node, ast.ClassDef):
            assert not any(ast.unparse(b).endswith("ArgumentParser") for b in node.bases), (path, node.name)
        elif isinstance(node, ast.Call):
            assert ast.unparse(node.func) != "argparse.ArgumentParser", f"{path}:{node.lineno}"


@pytest.mark.parametrize("module, argv", [("bench_ik", ["--n", "many"]), ("train", ["--epochs", "1"]),
                                          ("detect", ["--runs"]), ("pick", ["--bogus"])])
def test_a_usage_error_is_one_line_and_exit_2_in_process(module, argv, capsys):
    from pipelines._cli import run_cli

    assert run_cli(importlib.import_module(f"pipelines.{module}").main, argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and f"pipelines.{module} --help" in err[0]


def test_one_tuple_of_user_errors_for_the_cli_and_the_batch_workers():
    from pipelines import _cli, errors
    from pipelines.batch import runner

    assert _cli.USER_ERRORS is errors.USER_ERRORS is runner.USER_ERRORS


@pytest.mark.parametrize("sub", SUBPACKAGES)
def test_every_public_name_imports(sub):
    mod = importlib.import_module(f"pipelines.{sub}")
    for name in mod.__all__:
        assert getattr(mod, name) is not None, (sub, name)


def test_each_subpackage_error_derives_from_the_pipelines_base():
    from pipelines._cli import USER_ERRORS
    from pipelines.batch import BatchError
    from pipelines.dataset import DatasetError
    from pipelines.envs import EnvError
    from pipelines.errors import PipelineError
    from pipelines.fuzzing import FuzzError
    from pipelines.picking import PickingError
    from pipelines.recording import LogError
    from pipelines.study import StudyError

    for err in (BatchError, DatasetError, PickingError, LogError, StudyError, FuzzError, EnvError):
        assert issubclass(err, PipelineError) and err is not PipelineError
        assert issubclass(err, USER_ERRORS)


def test_pick_and_evaluate_take_the_same_round_flags_from_one_declaration():
    from pipelines import evaluate, pick
    from pipelines.picking import RoundConfig

    def round_dests(parser):
        return {a.dest for a in parser._actions} & {f for f in RoundConfig.__dataclass_fields__}

    declared = {n for n, f in RoundConfig.__dataclass_fields__.items() if "flag" in f.metadata}
    assert round_dests(pick.build_parser()) == round_dests(evaluate.build_parser()) == declared
    a = pick.build_parser().parse_args(["--scene", "pile", "--objects", "3", "--seed", "7"])
    b = evaluate.build_parser().parse_args(["--scene", "pile", "--objects", "3", "--seed", "7", "--out", "x"])
    own = {"place"}  # pick carries lifted objects to the bin, evaluate parks them (the protocol's removal)
    assert {k: getattr(a, k) for k in declared - own} == {k: getattr(b, k) for k in declared - own}
    assert (a.place, b.place) == ("bin", "park")
    assert evaluate.build_parser().parse_args(["--out", "x"]).scene == "single"  # evaluate's own default


def test_one_grasp_protocol_for_the_loop_and_the_trials():
    from pipelines.picking import protocol
    from pipelines.picking.trials import TrialTiming
    from robot import GRIPPER_MAX_WIDTH_M

    t = TrialTiming()
    assert (t.lift_m, t.success_rise_m) == (protocol.LIFT_HEIGHT_M, protocol.LIFT_SUCCESS_M)
    assert protocol.GRIPPER_MAX_OPENING_M == GRIPPER_MAX_WIDTH_M
    assert protocol.opening_for(0.03) == pytest.approx(0.03 + 2 * protocol.FINGER_CLEARANCE_M)
    assert protocol.opening_for(0.079) == protocol.GRIPPER_MAX_OPENING_M  # never beyond the stroke
    assert protocol.openings_to_try(0.05) == [0.05, 0.065, protocol.GRIPPER_MAX_OPENING_M]
    assert protocol.tcp_height_for(0.0) == protocol.MIN_TCP_Z_M
    # one verdict after the lift, for the loop (GraspExecutor.execute) and the trials (GraspTrials.trial)
    assert protocol.lift_verdict(True, protocol.LIFT_SUCCESS_M) == ""
    assert protocol.lift_verdict(True, 0.05) == protocol.Failure.SLIPPED
    assert protocol.lift_verdict(False, 0.05) == protocol.lift_verdict(False, 0.0) == protocol.Failure.MISSED
    for module in ("execute", "trials"):
        assert "lift_verdict(" in (ROOT / "picking" / f"{module}.py").read_text(), module


def test_failure_vocabulary_is_one_enum_that_reads_as_its_value():
    import json

    from pipelines.picking import Failure

    assert Failure.MISSED == "missed" and f"{Failure.MISSED}" == "missed" and str(Failure.COLLISION) == "collision"
    assert json.loads(json.dumps({"reason": Failure.SLIPPED})) == {"reason": "slipped"}
    assert {f.value for f in Failure} == {"unreachable", "collision", "missed", "slipped", "wrong-object", "unstable"}


def test_custom_planner_by_import_path_and_a_bad_one_names_the_choices():
    from pipelines.picking import OraclePlanner, PickingError, RoundConfig, make_planner

    cfg = RoundConfig(scene="single", planner="tests.pipelines.batch.faulty_planner:make", seed=3)
    planner = make_planner(cfg.planner, None, cfg)
    assert isinstance(planner, OraclePlanner) and planner.seed == 3
    with pytest.raises(PickingError, match="valid planners: ranet, ranet-raw, ranet-dense, oracle, sim-oracle, "
                                           "ranet-lookahead, naive"):
        RoundConfig(planner="magic")
    with pytest.raises(PickingError, match="cannot load planner"):
        make_planner("tests.no_such_module:make")


def test_committed_results_name_no_absolute_path():
    docs = ROOT.parent / "docs"
    for path in list(docs.rglob("*.json")) + list(docs.rglob("*.md")):
        text = path.read_text()
        for prefix in ('"/home/', '"/work/', '"/tmp/', '"/root/', "`/work/", " /work/"):
            assert prefix not in text, (path, prefix)
