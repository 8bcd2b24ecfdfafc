"""The fuzz case kinds: each case copies real seed inputs into its own folder, mutates one of them (or one
command-line value) and names the entry point and the arguments that read it.

Kinds (:data:`KINDS`):

- ``mcap``: a mutated episode log through ``pipelines.replay`` (``--summary``, ``--verify`` or a tiny
  ``--video``);
- ``checkpoint``: a mutated ``model.safetensors`` or ``config.json`` through ``pipelines.detect`` (scoring a
  1-image dataset, or drawing one RGB-D pair);
- ``mesh``: a mutated OBJ / ASCII STL / binary STL box as ``--objects-dir`` of ``pipelines.pick`` (single
  scene, naive planner, no log);
- ``dataset``: one mutated file of a Jacquard or Cornell folder (grasps, RGB, depth, index) scored by
  ``pipelines.detect --dataset`` with the tiny checkpoint;
- ``args``: one mutated command line (value replaced by an extreme one, value dropped, flag repeated, removed
  or added) of pick, evaluate, detect, replay, make_dataset, train or protocol_grid, around a base command whose
  valid run takes a second or two.

Case ``i`` of kind ``k`` under campaign seed ``s`` draws everything from ``numpy.random.default_rng([s, id(k),
i])``, so ``--seed s --case i`` rebuilds it.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np

from pipelines.fuzzing import mutators as mu
from pipelines.fuzzing.errors import FuzzError
from pipelines.fuzzing.seeds import SeedInputs

KINDS = ("mcap", "checkpoint", "mesh", "dataset", "args")
_KIND_IDS = {"mcap": 1, "checkpoint": 2, "mesh": 3, "dataset": 4, "args": 5}  # fixed: seeds stay valid


@dataclass
class Case:
    """One command on one mutated input."""

    kind: str
    index: int
    seed: int  # the campaign seed
    module: str  # entry point, e.g. "pipelines.replay"
    argv: list[str]
    mutation: str  # what was changed, precisely
    target: str = ""  # the mutated file (relative to the case folder) or flag
    workdir: str = ""  # the case folder (also the command's working directory)
    outputs: list[str] = field(default_factory=list)  # files the command writes: none may be left by an error
    exit_1_ok: bool = False  # replay --verify: exit code 1 means "the logged states differ" (documented)

    def to_dict(self) -> dict:
        return asdict(self)


def case_rng(seed: int, kind: str, index: int) -> np.random.Generator:
    """The Generator of case ``index`` of ``kind`` (see the module docstring)."""
    return np.random.default_rng([int(seed), _KIND_IDS[kind], int(index)])


def _choice(rng: np.random.Generator, options, p=None):
    return options[int(rng.choice(len(options), p=p))]


def _copy(src: str, dst: str) -> str:
    if os.path.isdir(src):
        shutil.copytree(src, dst)
    else:
        os.makedirs(os.path.dirname(dst), exist_ok=True)
        shutil.copyfile(src, dst)
    return dst


def _mutate_file(path: str, rng: np.random.Generator, table, weights=None) -> str:
    with open(path, "rb") as f:
        data = f.read()
    out, what = mu.mutate(data, rng, table, weights)
    with open(path, "wb") as f:
        f.write(out)
    return what


class _Folder:
    """The case folder: ``in/`` (mutated inputs), ``out/`` (what the command writes)."""

    def __init__(self, workdir: str):
        self.root = workdir
        self.inp = os.path.join(workdir, "in")
        self.out = os.path.join(workdir, "out")
        os.makedirs(self.inp, exist_ok=True)
        os.makedirs(self.out, exist_ok=True)

    def rel(self, path: str) -> str:
        return os.path.relpath(path, self.root)


# -- mcap ----------------------------------------------------------------------------------------------------

def _mcap_case(seeds: SeedInputs, rng: np.random.Generator, d: _Folder) -> dict:
    name = _choice(rng, ("round.mcap", "round_unchunked.mcap", "tiny.mcap", "tiny_unchunked.mcap"),
                   p=(0.2, 0.35, 0.1, 0.35))
    log = _copy(seeds.path("mcap", name), os.path.join(d.inp, name))
    what = _mutate_file(log, rng, mu.MCAP, weights={"truncate": 2.0, "records": 2.0, "length": 1.5})
    action = _choice(rng, ("summary", "verify", "verify+summary", "video", "video", "frame"))
    argv, outputs = [log], []
    if action in ("video", "frame"):
        if action == "video":
            out = os.path.join(d.out, "replay.mp4")
            argv += ["--video", out, "--fps", "5"]
        else:
            out = os.path.join(d.out, "still.png")
            argv += ["--frame-png", out] + (["--at-attempt", "0"] if rng.random() < 0.5 else [])
        argv += ["--width", "48", "--height", "32"]
        argv += _choice(rng, ([], ["--overlay"], ["--grid"], ["--follow"], ["--camera", "side"],
                              ["--view", "90,-30,1.2"]))
        outputs.append(out)
    else:
        argv += [f"--{a}" for a in action.split("+")]
    return {"module": "pipelines.replay", "argv": argv, "mutation": what, "target": d.rel(log),
            "outputs": outputs, "exit_1_ok": "verify" in action}


# -- checkpoint ----------------------------------------------------------------------------------------------

def _one_image_dataset(seeds: SeedInputs, dst: str) -> str:
    os.makedirs(dst, exist_ok=True)
    for f in sorted(os.listdir(seeds.path("jacquard"))):
        if f.startswith("s000000_"):
            shutil.copyfile(seeds.path("jacquard", f), os.path.join(dst, f))
    return dst


def _checkpoint_case(seeds: SeedInputs, rng: np.random.Generator, d: _Folder) -> dict:
    ckpt = _copy(seeds.path("checkpoint"), os.path.join(d.inp, "ckpt"))
    if rng.random() < 0.5:
        target = os.path.join(ckpt, "model.safetensors")
        what = _mutate_file(target, rng, mu.SAFETENSORS, weights={"header": 3.0, "numbers": 1.5})
    else:
        target = os.path.join(ckpt, "config.json")
        what = _mutate_file(target, rng, mu.JSON, weights={"json": 4.0, "numbers": 2.0})
    ck_arg = ckpt if rng.random() < 0.7 else os.path.join(ckpt, "model.safetensors")
    precision = _choice(rng, ("fp32", "bf16"))
    if rng.random() < 0.5:
        ds = _one_image_dataset(seeds, os.path.join(d.inp, "dataset"))
        out = os.path.join(d.out, "scores.json")
        argv = ["--dataset", ds, "--format", "jacquard", "--split", "all", "--json", out]
    else:
        out = os.path.join(d.out, "figure.png")
        argv = ["--rgb", seeds.path("image", "rgb.png"), "--depth", seeds.path("image", "depth.tiff"), "--out", out]
    return {"module": "pipelines.detect", "argv": [*argv, "--checkpoint", ck_arg, "--precision", precision],
            "mutation": what, "target": d.rel(target), "outputs": [out]}


# -- mesh ----------------------------------------------------------------------------------------------------

def _mesh_case(seeds: SeedInputs, rng: np.random.Generator, d: _Folder) -> dict:
    name = _choice(rng, ("box.obj", "box_ascii.stl", "box_binary.stl"))
    mesh = _copy(seeds.path("mesh", name), os.path.join(d.inp, "meshes", name))
    table = mu.FLOATS if name.endswith("binary.stl") else mu.TEXT
    what = _mutate_file(mesh, rng, table, weights={"numbers": 3.0, "lines": 2.0, "float32": 3.0})
    argv = ["--scene", "single", "--planner", "naive", "--no-log", "--objects-dir", os.path.dirname(mesh),
            "--seed", str(int(rng.integers(0, 4)))]
    if rng.random() < 0.3:
        argv += ["--object-scale", _choice(rng, ("0.5", "1.5", "1e-3", "0.01"))]
    return {"module": "pipelines.pick", "argv": argv, "mutation": what, "target": d.rel(mesh)}


# -- dataset -------------------------------------------------------------------------------------------------

def _dataset_case(seeds: SeedInputs, rng: np.random.Generator, d: _Folder) -> dict:
    fmt = _choice(rng, ("jacquard", "cornell"), p=(0.6, 0.4))
    root = _copy(seeds.path(fmt), os.path.join(d.inp, fmt))
    files = sorted(os.path.relpath(os.path.join(dp, f), root) for dp, _, fs in os.walk(root) for f in fs)
    weights = np.array([3.0 if f.endswith((".txt",)) else 0.5 if f.endswith("mask.png") else 1.5 for f in files])
    rel = files[int(rng.choice(len(files), p=weights / weights.sum()))]
    target = os.path.join(root, rel)
    if rel.endswith(".txt"):
        what = _mutate_file(target, rng, mu.TEXT, weights={"numbers": 3.0, "lines": 2.0})
    elif rel.endswith(".json"):
        what = _mutate_file(target, rng, mu.JSON, weights={"json": 4.0})
    elif rel.endswith(".tiff"):
        what = _mutate_file(target, rng, mu.FLOATS, weights={"float32": 3.0})
    else:
        what = _mutate_file(target, rng, mu.BINARY)
    out = os.path.join(d.out, "scores.json")
    split = _choice(rng, ("all", "image", "object"), p=(0.5, 0.25, 0.25))
    argv = ["--dataset", root, "--format", fmt, "--split", split, "--json", out, "--checkpoint",
            seeds.path("checkpoint"), "--precision", "fp32"]
    if fmt == "jacquard" and rng.random() < 0.3:
        argv += ["--depth-file", "stereo_depth"]
    return {"module": "pipelines.detect", "argv": argv, "mutation": what, "target": d.rel(target), "outputs": [out]}


# -- args ----------------------------------------------------------------------------------------------------

# What a flag's value is, to draw odd values of the same nature: "cost" flags (how much work a valid value
# asks for) only get values that are invalid or small, so that a valid case stays fast.
COST_VALUES = ("0", "-1", "-7", "-0", "nan", "inf", "", "3.5", "1e3", "0x10", "x", " ", "--1", "١", "1")
INT_VALUES = ("0", "-1", "-5", "7", "2147483648", "-9223372036854775809", "99999999999999999999999", "nan", "",
              "3.5", "1e9", "x", "١٢", " 3 ")
FLOAT_VALUES = mu.EXTREME_NUMBERS + ("1e-9", "0.999999", "1.0000001", "+1", "1_000")
TEXT_VALUES = ("", " ", "moon", "-", "--", ",", ",,", "a" * 300, "é", "..", "NaN", "None", "single,pile",
               "naive,moon", "\t", "x y", "%s%n", "{}", "oracle ")
VIEW_VALUES = ("", "90,-30,1", "90,-30", "nan,0,1", "0,0,0", "0,0,-1", "1e308,1e308,1e308", "0,-90,1,0,0,0",
               "0,-90,1,nan,0,0", "a,b,c", "0,0,1,2,3,4,5", ",,,", "inf,-inf,inf")
PLANNER_VALUES = ("os:sep", "math:pi", "os:getcwd", ".:x", "os.path:", ":", "no_such_mod:make",
                  "pipelines.picking:NaivePlanner", "tests.no:make", "a:b:c")
_PATH_KINDS = ("missing", "file", "dir", "empty", "long", "devnull", "nul-ish")


@dataclass(frozen=True)
class Flag:
    name: str
    kind: str  # cost, int, float, text, choice, planner, in_file, in_dir, out_file, out_dir, switch
    valid: tuple[str, ...] = ()  # cheap valid values (choices)


@dataclass(frozen=True)
class Command:
    module: str
    base: Callable[[SeedInputs, _Folder], list[str]]
    flags: tuple[Flag, ...]  # every flag of the command's parser (tests check the two agree)
    positional: str | None = None  # kind of the positional argument, if any
    pinned: tuple[str, ...] = ()  # flags whose default asks for a long job: never removed (cost flags neither)

    def removable(self, flag: str) -> bool:
        f = next((f for f in self.flags if f.name == flag), None)
        return f is not None and f.kind != "cost" and flag not in self.pinned


def _F(name, kind, *valid):
    return Flag(name, kind, tuple(valid))


_RUNTIMES = ("torch_fp32", "torch_bf16", "onnxruntime", "openvino", "openvino_bf16")
_ROUND_FLAGS = (_F("--scene", "choice", "single", "pile", "packed", "clutter"),
                _F("--planner", "planner", "naive", "oracle", "ranet"), _F("--seed", "int"),
                _F("--objects", "cost"), _F("--objects-dir", "in_dir"), _F("--object-scale", "float"),
                _F("--checkpoint", "in_file"), _F("--depth-noise", "choice", "none", "gaussian", "stereo"),
                _F("--runtime", "choice", *_RUNTIMES), _F("--families", "text", "primitive", "held-out"),
                _F("--place", "choice", "park", "bin"), _F("--collision-check", "choice", "observed", "simulator"),
                _F("--stop-below", "float"), _F("--critic", "in_file"), _F("--calibrator", "in_file"))

COMMANDS: dict[str, Command] = {
    "pick": Command("pipelines.pick", lambda s, d: ["--scene", "single", "--planner", "naive", "--no-log"],
                    (*_ROUND_FLAGS, _F("--log-dir", "out_dir"), _F("--no-log", "switch"), _F("--viewer", "switch")),
                    pinned=("--scene", "--planner")),
    "evaluate": Command("pipelines.evaluate", lambda s, d: [
        "--scene", "single", "--planner", "naive", "--rounds", "1", "--workers", "1", "--out",
        os.path.join(d.out, "eval")], (*_ROUND_FLAGS, _F("--out", "out_dir"), _F("--rounds", "cost"),
                                       _F("--seed-blocks", "cost"), _F("--workers", "cost"), _F("--resume", "switch"),
                                       _F("--log", "switch"), _F("--backend", "choice", "local")),
        pinned=("--scene", "--planner")),
    "detect": Command("pipelines.detect", lambda s, d: [
        "--dataset", s.path("jacquard"), "--format", "jacquard", "--split", "all", "--json",
        os.path.join(d.out, "scores.json"), "--checkpoint", s.path("checkpoint"), "--precision", "fp32"],
        (_F("--checkpoint", "in_file"), _F("--dataset", "in_dir"), _F("--format", "choice", "jacquard", "cornell"),
         _F("--split", "choice", "all", "image", "object"), _F("--depth-file", "choice", "perfect_depth",
                                                                  "stereo_depth"),
         _F("--seed", "int"), _F("--json", "out_file"), _F("--rgb", "in_file"), _F("--depth", "in_file"),
         _F("--out", "out_file"), _F("--precision", "choice", "fp32", "bf16"), _F("--max-grasps", "int"),
         _F("--runtime", "choice", *_RUNTIMES), _F("--holdout-families", "text", "held-out", "cup,lid"),
         _F("--critic", "in_file"))),
    "replay": Command("pipelines.replay", lambda s, d: [s.path("mcap", "tiny.mcap"), "--summary"],
                      (_F("--summary", "switch"), _F("--video", "out_file"),
                       _F("--camera", "text", "overhead", "perspective", "side"), _F("--view", "view"),
                       _F("--follow", "switch"), _F("--overlay", "switch"), _F("--grid", "switch"),
                       _F("--frame-png", "out_file"), _F("--at-attempt", "int", "0", "1"),
                       _F("--fps", "float"), _F("--width", "cost"), _F("--height", "cost"),
                       _F("--verify", "switch"), _F("--tolerance", "float"),
                       _F("--arm", "choice", "auto", "meshes", "capsules")), positional="in_file"),
    "make_dataset": Command("pipelines.make_dataset", lambda s, d: [
        "--out", os.path.join(d.out, "ds"), "--scenes", "1", "--objects-per-scene", "1", "--centres", "1",
        "--angles", "1", "--no-randomize"],
        (_F("--out", "out_dir"), _F("--scenes", "cost"), _F("--seed", "int"), _F("--objects-per-scene", "cost"),
         _F("--workers", "cost"), _F("--objects-dir", "in_dir"), _F("--object-scale", "float"),
         _F("--no-randomize", "switch"), _F("--centres", "cost"), _F("--angles", "cost"),
         _F("--scene-types", "text", "clutter", "pile,packed"), _F("--families", "text", "primitive", "seen"),
         _F("--states", "cost"), _F("--checkpoint", "in_file"), _F("--mine-top", "cost"),
         _F("--critic", "in_file"),
         _F("--randomize", "text", "lights", "camera,intrinsics"), _F("--trial-physics", "choice", "fast", "exact"),
         _F("--trial-lift-s", "float"), _F("--repeats", "cost"),
         _F("--mine-planner", "choice", "ranet", "ranet-dense"), _F("--trial-hand", "choice", "floating", "arm"))),
    "train": Command("pipelines.train", lambda s, d: [
        "--dataset", s.path("jacquard"), "--out", os.path.join(d.out, "run"), "--epochs", "1", "--batch-size", "2",
        "--base-width", "8", "--size", "32", "--max-train-images", "2", "--no-progress", "--precision", "fp32"],
        (_F("--dataset", "in_dir"), _F("--format", "choice", "jacquard", "cornell"),
         _F("--split", "choice", "image", "object", "all"), _F("--input", "choice", "rgbd", "rgb", "d"),
         _F("--epochs", "cost"), _F("--batch-size", "cost"), _F("--lr", "float"),
         _F("--lr-schedule", "choice", "constant", "cosine"), _F("--out", "out_dir"),
         _F("--arch", "choice", "ranet", "ggcnn2", "grconvnet"), _F("--base-width", "cost"),
         _F("--hc", "switch"), _F("--no-hc", "switch"), _F("--mac", "switch"), _F("--no-mac", "switch"),
         _F("--ca", "switch"), _F("--no-ca", "switch"), _F("--seed", "int"),
         _F("--precision", "choice", "fp32", "bf16", "auto"),
         _F("--depth", "choice", "perfect_depth", "stereo_depth"), _F("--negative-weight", "float"),
         _F("--val-from", "choice", "test", "train"), _F("--select-on", "choice", "accuracy", "quality_auc"),
         _F("--val-fraction", "float"),
         _F("--patience", "int"),
         _F("--no-augment", "switch"), _F("--size", "cost"), _F("--max-train-images", "cost"),
         _F("--resume", "switch"), _F("--no-progress", "switch"),
         _F("--holdout-families", "text", "held-out", "cup,lid"), _F("--init", "in_file")), pinned=("--precision",)),
    "protocol_grid": Command("pipelines.protocol_grid", lambda s, d: [
        "--out", os.path.join(d.out, "grid"), "--scenes", "single", "--planners", "naive", "--depth-noise", "none",
        "--rounds", "1", "--seed-blocks", "1", "--objects", "1", "--workers", "1"],
        (_F("--out", "out_dir"), _F("--scenes", "text", "single"), _F("--planners", "planner", "naive", "oracle"),
         _F("--depth-noise", "text", "none", "gaussian"), _F("--rounds", "cost"), _F("--seed-blocks", "cost"),
         _F("--seed", "int"), _F("--objects", "cost"), _F("--workers", "cost"), _F("--checkpoint", "in_file")),
        pinned=("--scenes", "--planners", "--depth-noise")),
}


def _path_value(kind: str, seeds: SeedInputs, d: _Folder, rng: np.random.Generator) -> str:
    """An odd path for an input (in_file / in_dir) or output (out_file / out_dir) flag, inside the case folder."""
    blocker = os.path.join(d.inp, "a_file")
    if not os.path.exists(blocker):
        with open(blocker, "w") as f:
            f.write("not what you expected\n")
    pick = _choice(rng, _PATH_KINDS)
    if pick == "missing":
        return os.path.join(d.inp, "missing", "thing")
    if pick == "file":
        return blocker if kind.endswith("dir") else os.path.join(blocker, "below")
    if pick == "dir":
        return d.inp
    if pick == "empty":
        return ""
    if pick == "long":
        return os.path.join(d.out, "n" * 300)
    if pick == "devnull":
        return "/dev/null" if kind.startswith("in") else os.path.join(d.out, "dev", "null")
    # a real input of another kind (an MCAP where a checkpoint is expected, a checkpoint as a dataset...)
    if kind.startswith("in"):
        return _choice(rng, (seeds.path("mcap", "tiny.mcap"), seeds.path("checkpoint"), seeds.path("mesh"),
                             seeds.path("image", "rgb.png"), seeds.path("checkpoint", "config.json")))
    return "-dash-name"  # relative to the case folder, looks like a flag


def _value(flag: Flag, seeds: SeedInputs, d: _Folder, rng: np.random.Generator) -> str:
    k = flag.kind
    if k in ("in_file", "in_dir", "out_file", "out_dir"):
        return _path_value(k, seeds, d, rng)
    if flag.valid and rng.random() < 0.25:
        return _choice(rng, flag.valid)
    pool = {"cost": COST_VALUES, "int": INT_VALUES, "float": FLOAT_VALUES, "text": TEXT_VALUES,
            "choice": TEXT_VALUES, "planner": PLANNER_VALUES + TEXT_VALUES[:6], "view": VIEW_VALUES}[k]
    return _choice(rng, pool)


def _flag_positions(argv: list[str], flags: dict[str, Flag]) -> list[int]:
    return [i for i, a in enumerate(argv) if a in flags and flags[a].kind != "switch" and i + 1 < len(argv)]


def _args_case(seeds: SeedInputs, rng: np.random.Generator, d: _Folder) -> dict:
    name = _choice(rng, sorted(COMMANDS))
    cmd = COMMANDS[name]
    flags = {f.name: f for f in cmd.flags}
    argv = list(cmd.base(seeds, d))
    ops = []
    for _ in range(1 if rng.random() < 0.75 else 2):
        op = _choice(rng, ("replace", "replace", "replace", "add", "add", "drop_value", "remove", "repeat",
                           "unknown", "positional"))
        valued = _flag_positions(argv, flags)
        if op == "positional" and cmd.positional is None:
            op = "replace"
        if op in ("replace", "drop_value", "repeat", "remove") and not valued:
            op = "add"
        if op == "replace":
            i = _choice(rng, valued)
            v = _value(flags[argv[i]], seeds, d, rng)
            ops.append(f"{argv[i]} {argv[i + 1]!r} -> {v!r}")
            argv[i + 1] = v
        elif op == "drop_value":
            i = _choice(rng, valued)
            ops.append(f"{argv[i]} without its value")
            argv = argv[:i] + argv[i + 2:] + [argv[i]]  # the bare flag last: argparse sees it without a value
        elif op == "remove":
            i = _choice(rng, [i for i in valued if cmd.removable(argv[i])] or valued)
            if not cmd.removable(argv[i]):  # only long-job flags left: replace the value instead
                v = _value(flags[argv[i]], seeds, d, rng)
                ops.append(f"{argv[i]} {argv[i + 1]!r} -> {v!r}")
                argv[i + 1] = v
                continue
            ops.append(f"remove {argv[i]} {argv[i + 1]!r}")
            argv = argv[:i] + argv[i + 2:]
        elif op == "repeat":
            i = _choice(rng, valued)
            v = _value(flags[argv[i]], seeds, d, rng)
            ops.append(f"repeat {argv[i]} with {v!r}")
            argv += [argv[i], v]
        elif op == "unknown":
            bogus = _choice(rng, ("--bogus", "-x", "--scene=", "--", "---", "--seed=1=2", "-"))
            ops.append(f"add {bogus!r}")
            argv.append(bogus)
        elif op == "positional":
            v = _path_value(cmd.positional, seeds, d, rng)
            ops.append(f"positional {argv[0]!r} -> {v!r}")
            argv[0] = v
        else:  # add a flag of the command's own parser
            flag = _choice(rng, cmd.flags)
            if flag.kind == "switch":
                ops.append(f"add {flag.name}")
                argv.append(flag.name)
            else:
                v = _value(flag, seeds, d, rng)
                ops.append(f"add {flag.name} {v!r}")
                argv += [flag.name, v]
    return {"module": cmd.module, "argv": argv, "mutation": "; ".join(ops), "target": name,
            "exit_1_ok": name == "replay" and "--verify" in argv}


_BUILDERS = {"mcap": _mcap_case, "checkpoint": _checkpoint_case, "mesh": _mesh_case, "dataset": _dataset_case,
             "args": _args_case}


def build_case(kind: str, seeds: SeedInputs, seed: int, index: int, workdir: str) -> Case:
    """Case ``index`` of ``kind``: its inputs copied and mutated under ``workdir`` (created, must be new)."""
    if kind not in _BUILDERS:
        raise FuzzError(f"unknown fuzz kind {kind!r}; valid kinds: {', '.join(KINDS)}, all")
    os.makedirs(workdir, exist_ok=False)
    d = _Folder(workdir)
    spec = _BUILDERS[kind](seeds, case_rng(seed, kind, index), d)
    return Case(kind=kind, index=index, seed=seed, workdir=workdir, **spec)
