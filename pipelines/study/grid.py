"""Clutter removal at the field's protocol (VGN / GIGA / EdgeGraspNet): a grid of scene x planner x depth noise.

Every cell is one :func:`pipelines.batch.evaluate` of ``seed_blocks`` blocks of ``rounds`` rounds in
``OUT/<scene>_<planner>_<noise>/``, with the same seeds for every cell (so the planners see identical scenes) and
``resume`` on: running the grid again resumes where it stopped, and finished cells are read back without running
a round. ``OUT/grid.json`` holds every cell's figures (pooled Wilson 95 % intervals, mean +- std over the blocks,
failure reasons, no-feasible-grasp stops, the gap to the ``sim-oracle`` ceiling) and the exact command that
reproduces it; ``OUT/grid.md`` tabulates them per scene beside published simulated figures for context, and
``OUT/grid.png`` plots them.

    from pipelines.study.grid import GridConfig, run_grid
    grid = run_grid(GridConfig(out="runs/protocol", scenes=("pile",), planners=("ranet", "sim-oracle")))
"""

from __future__ import annotations

import numbers
import os
import shlex
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

from pipelines.batch import EPISODES_FILE, SUMMARY_FILE, EvaluateConfig, evaluate, read_episodes, select_episodes
from pipelines.common.files import ensure_writable_dir, read_json, relative_path, write_json_atomic
from pipelines.common.flags import flag
from pipelines.picking import DEFAULT_PLANNER, PLANNERS, PickingError, RoundConfig, check_planner_name, make_planner
from pipelines.study.errors import StudyError
from ranet.provenance import provenance
from scenes.noise import DEPTH_NOISE
from scenes.scene import SCENES, scene_names

GRID_JSON = "grid.json"
GRID_MD = "grid.md"
GRID_PNG = "grid.png"
CEILING = "sim-oracle"  # the planner every other one is reported as a gap to
DEFAULT_SEED = 1_000_000  # a seed range no dataset generation uses

# Published simulated clutter-removal figures, for context only: other simulators, object sets and grippers.
PUBLISHED_SETUP = "5 objects per round, 100 rounds x 5 seeds, Gaussian depth noise; their simulator and objects"
PUBLISHED = (
    {"method": "EdgeGraspNet", "scene": "pile", "grasp_success_rate": 0.899, "declutter_rate": 0.928},
    {"method": "VN-EdgeGraspNet", "scene": "packed", "grasp_success_rate": 0.923, "declutter_rate": None},
    {"method": "GIGA", "scene": "packed", "grasp_success_rate": 0.885, "declutter_rate": None},
)


def comma_list(text: str) -> tuple[str, ...]:
    """``"a,b, c"`` -> ``("a", "b", "c")`` (the value parser of the grid's list flags)."""
    return tuple(x.strip() for x in str(text).split(",") if x.strip())


@dataclass
class GridConfig:
    """The grid. Fields with ``flag(...)`` are ``pipelines.protocol_grid``'s flags."""

    out: str = field(metadata=flag("output folder: a sub-folder per cell, grid.json, grid.md, grid.png",
                                   metavar="OUT"))
    scenes: tuple[str, ...] = field(default=("pile", "packed"), metadata=flag(
        "comma-separated scenes", type=comma_list, choices=scene_names, metavar="A,B"))
    planners: tuple[str, ...] = field(default=(DEFAULT_PLANNER, CEILING), metadata=flag(
        "comma-separated planners (or module:factory)", type=comma_list, choices=lambda: PLANNERS, metavar="A,B"))
    depth_noise: tuple[str, ...] = field(default=("none", "gaussian"), metadata=flag(
        "comma-separated depth noise models", type=comma_list, choices=lambda: DEPTH_NOISE, metavar="A,B"))
    rounds: int = field(default=100, metadata=flag("rounds per seed block"))
    seed_blocks: int = field(default=5, metadata=flag("seed blocks per cell", metavar="K"))
    seed: int = field(default=DEFAULT_SEED, metadata=flag("first seed (the same seeds for every cell)"))
    objects: int | None = field(default=5, metadata=flag("objects per round, as in the field's protocol", type=int))
    workers: int = field(default=1, metadata=flag("processes running rounds"))
    checkpoint: str | None = field(default=None, metadata=flag(
        "RANET checkpoint for ranet-based planners (default: the shipped one)"))

    def __post_init__(self):
        self.scenes = _names(self.scenes, "scene", "scenes", scene_names(), lambda s: s in SCENES)
        self.planners = _names(self.planners, "planner", "planners", [*PLANNERS, "module:factory"], _is_planner)
        self.depth_noise = _names(self.depth_noise, "depth noise", "depth-noise", DEPTH_NOISE,
                                  lambda s: s in DEPTH_NOISE)
        for name in ("rounds", "seed_blocks", "workers"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise StudyError(f"--{name.replace('_', '-')} must be an integer >= 1, got {value!r}")
        if self.objects is not None and (isinstance(self.objects, bool) or int(self.objects) < 1):
            raise StudyError(f"--objects must be a positive integer, got {self.objects!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, numbers.Integral) or self.seed < 0:
            raise StudyError(f"--seed must be an integer >= 0, got {self.seed!r}")

    @property
    def seeds(self) -> list[int]:
        return [self.seed + i for i in range(self.rounds * self.seed_blocks)]


def _is_planner(name: str) -> bool:
    try:
        check_planner_name(name)
    except PickingError:
        return False
    return True


def _names(value, what: str, option: str, valid, ok: Callable[[str], bool]) -> tuple[str, ...]:
    names = comma_list(value) if isinstance(value, str) else tuple(value)
    if not names:
        raise StudyError(f"--{option} is empty; valid {option.replace('-', ' ')}: {', '.join(valid)}")
    for name in names:
        if not isinstance(name, str) or not ok(name):
            raise StudyError(f"unknown {what} {name!r} in --{option}; valid {option.replace('-', ' ')}: "
                             f"{', '.join(valid)}")
    return tuple(dict.fromkeys(names))  # order kept, duplicates dropped


@dataclass(frozen=True)
class Cell:
    scene: str
    planner: str
    depth_noise: str
    evaluate: EvaluateConfig

    @property
    def name(self) -> str:
        return os.path.basename(self.evaluate.out)


def cell_name(scene: str, planner: str, noise: str) -> str:
    """The cell's folder under OUT: ``<scene>_<planner>_<noise>`` (a module:factory planner made path-safe)."""
    slug = planner.replace(":", "_").replace(".", "_").replace(os.sep, "_")
    return f"{scene}_{slug}_{noise}"


def grid_cells(cfg: GridConfig) -> list[Cell]:
    """Every cell's evaluation (scene-major, then planner, then noise); the round options are checked here."""
    cells = []
    for scene in cfg.scenes:
        for planner in cfg.planners:
            for noise in cfg.depth_noise:
                rc = RoundConfig(scene=scene, planner=planner, seed=cfg.seed, objects=cfg.objects,
                                 checkpoint=cfg.checkpoint, depth_noise=noise)
                ec = EvaluateConfig(out=os.path.join(cfg.out, cell_name(scene, planner, noise)), round=rc,
                                    rounds=cfg.rounds, seed_blocks=cfg.seed_blocks, workers=cfg.workers, resume=True)
                cells.append(Cell(scene, planner, noise, ec))
    return cells


def _quoted(parts: list) -> str:
    return " ".join(str(x) if i < 3 else shlex.quote(str(x)) for i, x in enumerate(parts))


def cell_command(cell: Cell) -> str:
    """The ``python -m pipelines.evaluate`` command that reproduces (or resumes) the cell in its folder."""
    ec, rc = cell.evaluate, cell.evaluate.round
    parts = ["python", "-m", "pipelines.evaluate", "--scene", rc.scene, "--planner", rc.planner,
             "--depth-noise", rc.depth_noise]
    if rc.objects is not None:
        parts += ["--objects", rc.objects]
    if rc.checkpoint:
        parts += ["--checkpoint", relative_path(rc.checkpoint)]
    parts += ["--seed", rc.seed, "--rounds", ec.rounds, "--seed-blocks", ec.seed_blocks, "--workers", ec.workers,
              "--out", relative_path(ec.out), "--resume"]
    return _quoted(parts)


def grid_command(cfg: GridConfig) -> str:
    """The ``python -m pipelines.protocol_grid`` command of the whole grid."""
    parts = ["python", "-m", "pipelines.protocol_grid", "--out", relative_path(cfg.out),
             "--scenes", ",".join(cfg.scenes), "--planners", ",".join(cfg.planners),
             "--depth-noise", ",".join(cfg.depth_noise), "--rounds", cfg.rounds,
             "--seed-blocks", cfg.seed_blocks, "--seed", cfg.seed, "--workers", cfg.workers]
    if cfg.objects is not None:
        parts += ["--objects", cfg.objects]
    if cfg.checkpoint:
        parts += ["--checkpoint", relative_path(cfg.checkpoint)]
    return _quoted(parts)


# Round options that must match for a cell folder's rounds to be resumed (episodes record scene and planner only).
_RESUME_KEYS = ("objects", "depth_noise", "objects_dir", "object_scale", "max_failures_in_a_row", "max_attempts",
                "speed_fraction")


def check_cell_folder(cell: Cell) -> None:
    """Refuse a cell folder whose summary.json holds rounds of other round options (they would be mixed in)."""
    old = read_json(os.path.join(cell.evaluate.out, SUMMARY_FILE))
    if not isinstance(old, dict) or not isinstance(old.get("config"), dict):
        return
    new, was = asdict(cell.evaluate.round), {"depth_noise": "none"} | old["config"]
    ckpt = [os.path.abspath(c) if c else None for c in (was.get("checkpoint"), new["checkpoint"])]
    diff = [k for k in _RESUME_KEYS if was.get(k) != new[k]] + (["checkpoint"] if ckpt[0] != ckpt[1] else [])
    if diff:
        raise StudyError(f"{relative_path(cell.evaluate.out)} holds rounds of other options ("
                         + ", ".join(f"{k}={was.get(k)!r}, here {new[k]!r}" for k in diff)
                         + "); use another --out or remove that folder")


def done_rounds(cell: Cell) -> int:
    """Rounds of the cell already in its episodes file (what ``resume`` will not run again)."""
    path = os.path.join(cell.evaluate.out, EPISODES_FILE)
    if not os.path.exists(path):
        return 0
    return len(select_episodes(read_episodes(path)[1], cell.evaluate.seeds))


_FIGURES = ("rounds", "errors", "error_seeds", "objects", "attempts", "successes", "grasp_success_rate",
            "grasp_success_ci95", "declutter_rate", "declutter_ci95", "rounds_cleared", "cleared_rate",
            "cleared_ci95", "no_feasible_grasp_stops", "block_mean_std", "failure_reasons")


def cell_record(cell: Cell, summary: dict) -> dict:
    """A cell's entry of grid.json: what it is, how to reproduce it and its figures."""
    seeds = cell.evaluate.seeds
    rec = {"cell": cell.name, "scene": cell.scene, "planner": cell.planner, "depth_noise": cell.depth_noise,
           "folder": relative_path(cell.evaluate.out),
           "summary": relative_path(os.path.join(cell.evaluate.out, SUMMARY_FILE)),
           "command": cell_command(cell), "seeds": f"{seeds[0]}..{seeds[-1]}",
           "seed_blocks": cell.evaluate.seed_blocks, "rounds_per_block": cell.evaluate.rounds}
    rec.update({k: summary[k] for k in _FIGURES})
    rec["blocks"] = summary.get("blocks", [])
    rec["gap_to_sim_oracle"] = None
    return rec


def add_gaps(records: list[dict]) -> None:
    """Each non-ceiling cell's gap (percentage points, negative: below) to the sim-oracle cell of its scene and
    depth noise, where that cell exists."""
    ceilings = {(r["scene"], r["depth_noise"]): r for r in records if r["planner"] == CEILING}
    for r in records:
        top = ceilings.get((r["scene"], r["depth_noise"]))
        if top is None or r["planner"] == CEILING:
            r["gap_to_sim_oracle"] = None
            continue
        r["gap_to_sim_oracle"] = {
            "grasp_success_points": 100 * (r["grasp_success_rate"] - top["grasp_success_rate"]),
            "declutter_points": 100 * (r["declutter_rate"] - top["declutter_rate"])}


def run_grid(cfg: GridConfig, on_cell: Callable[[dict, dict], None] | None = None,
             on_round: Callable[[str, dict, list[dict]], None] | None = None,
             on_start: Callable[[int, int], None] | None = None, warn: Callable[[str], None] | None = None) -> dict:
    """Run (or resume) every cell, then write grid.json, grid.md and grid.png (also after each cell).

    Every name and option is checked, and every planner built once (a bad checkpoint fails here), before the
    first round. ``on_start(rounds, done)``: the grid's rounds and those already done; ``on_round(cell, episode,
    finished)`` after each round (``finished``: that cell's episodes so far); ``on_cell(record, summary)`` after
    each cell; ``warn(message)``: retries and skipped lines. Returns the grid.json content.
    """
    cells = grid_cells(cfg)
    for cell in cells:
        check_cell_folder(cell)
    for planner in cfg.planners:
        make_planner(planner, cfg.checkpoint, cells[[c.planner for c in cells].index(planner)].evaluate.round)
    out = ensure_writable_dir(cfg.out)
    if on_start is not None:
        on_start(len(cells) * len(cfg.seeds), sum(done_rounds(c) for c in cells))
    records: list[dict] = []
    grid: dict = {}
    for cell in cells:
        def round_done(ep: dict, finished: list[dict], name: str = cell.name) -> None:
            if on_round is not None:
                on_round(name, ep, finished)

        summary = evaluate(cell.evaluate, on_round=round_done, warn=warn)
        records.append(cell_record(cell, summary))
        add_gaps(records)
        grid = _grid(cfg, records, [c.name for c in cells[len(records):]])
        write_outputs(grid, out)
        if on_cell is not None:
            on_cell(records[-1], summary)
    return grid


def _grid(cfg: GridConfig, records: list[dict], pending: list[str]) -> dict:
    seeds = cfg.seeds
    return {"command": grid_command(cfg), "config": dict(asdict(cfg), out=relative_path(cfg.out),
                                                         checkpoint=cfg.checkpoint and relative_path(cfg.checkpoint)),
            "seeds": f"{seeds[0]}..{seeds[-1]}",
            "blocks": [f"{seeds[b * cfg.rounds]}..{seeds[(b + 1) * cfg.rounds - 1]}" for b in range(cfg.seed_blocks)],
            "files": {k: relative_path(os.path.join(cfg.out, n))
                      for k, n in (("json", GRID_JSON), ("markdown", GRID_MD), ("plot", GRID_PNG))},
            "cells": records, "pending": pending,
            "published": {"note": "other simulators and object sets: context, not comparable", "setup": PUBLISHED_SETUP,
                          "rows": [dict(r) for r in PUBLISHED]}}


def write_outputs(grid: dict, out: str) -> None:
    from ranet.runtimes import choose_runtime

    choice = choose_runtime()  # the network planners' runtime (no cell names another)
    grid["provenance"] = provenance(choice.name, choice.precision)
    write_json_atomic(os.path.join(out, GRID_JSON), grid)
    with open(os.path.join(out, GRID_MD + ".tmp"), "w") as f:
        f.write(grid_markdown(grid))
    os.replace(os.path.join(out, GRID_MD + ".tmp"), os.path.join(out, GRID_MD))
    plot_grid(grid, os.path.join(out, GRID_PNG))


# -- the report ------------------------------------------------------------------------------------------------
def _pct_ci(rate: float, ci: list[float]) -> str:
    return f"{100 * rate:.1f} [{100 * ci[0]:.1f}, {100 * ci[1]:.1f}]"


def _mean_std(ms: list[float]) -> str:
    return f"{100 * ms[0]:.1f} ± {100 * ms[1]:.1f}"


def _points(x: float) -> str:
    return f"{x:+.1f}".replace("-", "−")


def grid_markdown(grid: dict) -> str:
    """grid.md: a table per scene, the failure reasons, published figures for context, the commands."""
    c = grid["config"]
    lines = ["# Clutter removal at the field's protocol", "",
             (f"{c['objects']} objects per round" if c["objects"] else "the scenes' default number of objects")
             + f"; {c['seed_blocks']} seed blocks × "
             f"{c['rounds']} rounds per cell (seeds {grid['seeds']}: blocks {', '.join(grid['blocks'])}), the same "
             "seeds for every cell, so every planner sees the same scenes. Grasp success = successes / attempts, "
             "declutter = objects removed / objects. [95 % CI]: the pooled Wilson interval; mean ± std: over the "
             "seed blocks (std with ddof = 1). Gap: percentage points to the `sim-oracle` row of the same depth "
             "noise (the ceiling of this arm, gripper and physics; negative = below it).", ""]
    if grid["pending"]:
        lines += [f"**Partial grid**: {len(grid['pending'])} cell(s) still to run: {', '.join(grid['pending'])}.", ""]
    header = ("| planner | depth noise | grasp success % [95 % CI] | declutter % [95 % CI] | mean ± std over blocks "
              "(grasp success / declutter %) | rounds | attempts | no-feasible-grasp stops | gap to sim-oracle "
              "(grasp success / declutter, points) |")
    for scene in dict.fromkeys(r["scene"] for r in grid["cells"]):
        lines += [f"## {scene}", "", header, "|---|---|---|---|---|---|---|---|---|"]
        for r in (r for r in grid["cells"] if r["scene"] == scene):
            gap = r["gap_to_sim_oracle"]
            gap_s = ("—" if gap is None else
                     f"{_points(gap['grasp_success_points'])} / {_points(gap['declutter_points'])}")
            rounds = f"{r['rounds']}" + (f" ({r['errors']} errors)" if r["errors"] else "")
            ms = r["block_mean_std"]
            cells = [r["planner"], r["depth_noise"], _pct_ci(r["grasp_success_rate"], r["grasp_success_ci95"]),
                     _pct_ci(r["declutter_rate"], r["declutter_ci95"]),
                     f"{_mean_std(ms['grasp_success_rate'])} / {_mean_std(ms['declutter_rate'])}", rounds,
                     r["attempts"], r["no_feasible_grasp_stops"], gap_s]
            lines.append("| " + " | ".join(str(x) for x in cells) + " |")
        lines += ["", "Failure reasons (failed attempts):", ""]
        for r in (r for r in grid["cells"] if r["scene"] == scene):
            reasons = ", ".join(f"{k} {v}" for k, v in r["failure_reasons"].items()) or "none"
            lines.append(f"- {r['planner']} / {r['depth_noise']}: {reasons}; tables cleared {r['rounds_cleared']} of "
                         f"{r['rounds'] - r['errors']} rounds")
        lines.append("")
    pub = grid["published"]
    lines += ["## Published simulated figures (context only)", "",
              f"**Other simulators, object sets and grippers**, not comparable with the rows above "
              f"({pub['setup']}).", "",
              "| method | scene | grasp success % | declutter % |", "|---|---|---|---|"]
    for p in pub["rows"]:
        dr = "—" if p["declutter_rate"] is None else f"{100 * p['declutter_rate']:.1f}"
        lines.append(f"| {p['method']} | {p['scene']} | {100 * p['grasp_success_rate']:.1f} | {dr} |")
    lines += ["", "## Reproduce", "", "The grid (rerunning it resumes; finished cells are read back):", "", "```",
              grid["command"], "```", "", "One cell:", "", "```"] + [r["command"] for r in grid["cells"]] + ["```", ""]
    return "\n".join(lines)


def plot_grid(grid: dict, path: str) -> str:
    """Bars of grasp success and declutter per cell with their Wilson 95 % intervals, one panel per scene."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # no pyplot: no global backend state
    from matplotlib.figure import Figure

    scenes = list(dict.fromkeys(r["scene"] for r in grid["cells"])) or ["(no cell yet)"]
    width = max(6.0, 1.2 * max(1, max(sum(r["scene"] == s for r in grid["cells"]) for s in scenes)) + 2)
    fig = Figure(figsize=(width, 3.8 * len(scenes)), dpi=100)
    FigureCanvasAgg(fig)
    for i, scene in enumerate(scenes):
        ax = fig.add_subplot(len(scenes), 1, i + 1)
        rows = [r for r in grid["cells"] if r["scene"] == scene]
        for k, (key, label, color) in enumerate((("grasp_success", "grasp success", "tab:blue"),
                                                 ("declutter", "declutter", "tab:orange"))):
            rates = [r[f"{key}_rate"] for r in rows]
            err = [[r - r_[f"{key}_ci95"][0] for r, r_ in zip(rates, rows, strict=True)],
                   [r_[f"{key}_ci95"][1] - r for r, r_ in zip(rates, rows, strict=True)]]
            xs = [j + (k - 0.5) * 0.38 for j in range(len(rows))]
            ax.bar(xs, rates, width=0.38, color=color, label=label, yerr=err if rows else None, capsize=3)
        ax.set_xticks(range(len(rows)), [f"{r['planner']}\n{r['depth_noise']}" for r in rows], fontsize=8)
        ax.set_ylim(0, 1.25)
        ax.set_yticks([0, 0.2, 0.4, 0.6, 0.8, 1.0])
        ax.set_ylabel("rate (95 % CI)")
        ax.set_title(f"{scene}: {grid['config']['seed_blocks']} x {grid['config']['rounds']} rounds per cell",
                     fontsize=10)
        ax.legend(loc="upper center", ncol=2, fontsize=8, frameon=False)
    fig.tight_layout()
    fig.savefig(path, format="png")
    return path
