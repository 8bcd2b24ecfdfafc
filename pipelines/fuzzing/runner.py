"""Running fuzz cases: each one in a forked child with a time limit, its outcome judged from exit code and stderr.

The child calls the entry point's ``main`` through the CLI layer's ``run_cli`` (passed in by the caller, so this
library never imports the CLI layer), with stdout/stderr redirected to files at the descriptor level (so
messages written by C libraries count too), its own process group (killed as a whole at the time limit), an
address-space limit and one thread. The parent imports the entry points once before forking, so a case costs
what its command costs, not an interpreter start.

Outcomes (:data:`OUTCOMES`): ``success`` (exit 0), ``warning`` (exit 0 with a warning on stderr: a partial
result), ``mismatch`` (exit 1 of ``replay --verify``: the logged states differ, as documented),
``user_error`` (exit 2 with exactly one stderr line) and the failures (:data:`FAILURES`): ``traceback``
("Traceback" on stderr), ``noisy_error`` (exit 2 with more or less than one stderr line), ``bad_exit`` (any
other exit code), ``crash`` (killed by a signal), ``hang`` (still running at the time limit), ``half_written``
(a ``*.tmp`` file left behind, or an output file left by a failed command).
"""

from __future__ import annotations

import faulthandler
import importlib
import os
import re
import resource
import shutil
import signal
import sys
import tempfile
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field

from pipelines.common.files import REPO_ROOT, write_json_atomic
from pipelines.fuzzing.cases import KINDS, Case, build_case
from pipelines.fuzzing.errors import FuzzError
from pipelines.fuzzing.seeds import SeedInputs, check_seed_folder, make_seed_inputs

OUTCOMES = ("success", "warning", "mismatch", "user_error", "traceback", "noisy_error", "bad_exit", "crash",
            "hang", "half_written")
FAILURES = ("traceback", "noisy_error", "bad_exit", "crash", "hang", "half_written")
DEFAULT_TIME_LIMIT_S = 20.0
DEFAULT_MEMORY_BYTES = 6 << 30  # address space of one case (torch + MuJoCo + EGL need about 3 GiB)
MODULES = {"mcap": ("pipelines.replay", "pipelines.picking.display"), "checkpoint": ("pipelines.detect",),
           "mesh": ("pipelines.pick",),
           "dataset": ("pipelines.detect",),
           "args": ("pipelines.pick", "pipelines.evaluate", "pipelines.detect", "pipelines.replay",
                    "pipelines.make_dataset", "pipelines.train", "pipelines.protocol_grid")}
_WARNING = re.compile(r"^(?:\S+: )?warning\b", re.IGNORECASE | re.MULTILINE)

RunCli = Callable[[Callable, Sequence[str]], int]


@dataclass
class CaseResult:
    case: Case
    outcome: str
    rc: int | None  # exit code (None: killed)
    wall_s: float
    stderr: str
    stdout_tail: str = ""
    signal: int | None = None
    leftovers: list[str] = field(default_factory=list)  # half-written files, relative to the case folder

    @property
    def failed(self) -> bool:
        return self.outcome in FAILURES


def _single_thread() -> None:
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)
    cv2 = sys.modules.get("cv2")
    if cv2 is not None:
        cv2.setNumThreads(1)


def _exit_code(exc: SystemExit) -> int:
    if exc.code is None:
        return 0
    if isinstance(exc.code, int):
        return exc.code
    sys.stderr.write(f"{exc.code}\n")
    return 1


def _child(fn: Callable[[], int], workdir: str, memory_bytes: int | None) -> None:
    """In the forked child: redirect, limit, run ``fn``, exit with its code. Never returns."""
    rc = 1
    try:
        os.setpgid(0, 0)
        faulthandler.disable()  # as in a plain `python -m` (pytest enables it, writing to its own descriptor)
        if memory_bytes:
            resource.setrlimit(resource.RLIMIT_AS, (memory_bytes, memory_bytes))
        null = os.open(os.devnull, os.O_RDONLY)
        out = os.open(os.path.join(workdir, "stdout.txt"), os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        err = os.open(os.path.join(workdir, "stderr.txt"), os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        os.dup2(null, 0)
        os.dup2(out, 1)
        os.dup2(err, 2)
        # Python-level streams on those descriptors, whatever the parent had (pytest's capture, say)
        sys.stdin = open(0, closefd=False)  # noqa: SIM115 - lives until os._exit
        sys.stdout = open(1, "w", buffering=1, closefd=False)  # noqa: SIM115
        sys.stderr = open(2, "w", buffering=1, errors="backslashreplace", closefd=False)  # noqa: SIM115
        sys.path[:] = [p or os.getcwd() for p in sys.path]  # '' (python -c) must not become the case folder
        os.chdir(workdir)
        _single_thread()
        rc = fn()
    except SystemExit as exc:
        rc = _exit_code(exc)
    except BaseException:  # noqa: BLE001 - a traceback is an outcome here, written where the case's stderr goes
        traceback.print_exc()
        rc = 1
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(rc & 0xFF if isinstance(rc, int) else 1)


def _entry_point(case: Case, run_cli: RunCli) -> Callable[[], int]:
    def fn() -> int:
        sys.argv = [case.module]
        return run_cli(importlib.import_module(case.module).main, list(case.argv))

    return fn


class _Running:
    """A forked child and its deadline."""

    def __init__(self, fn: Callable[[], int], workdir: str, time_limit_s: float, memory_bytes: int | None):
        sys.stdout.flush()
        sys.stderr.flush()
        self.t0 = time.perf_counter()
        self.deadline = self.t0 + time_limit_s
        self.pid = os.fork()
        if self.pid == 0:
            _child(fn, workdir, memory_bytes)
        self.status: int | None = None
        self.timed_out = False
        self.wall_s = 0.0

    def poll(self) -> bool:
        """True once the child is finished (or killed at its deadline)."""
        if self.status is not None:
            return True
        pid, status = os.waitpid(self.pid, os.WNOHANG)
        if pid == 0 and time.perf_counter() < self.deadline:
            return False
        if pid == 0:
            self.timed_out = True
            self._kill_group()
            _, status = os.waitpid(self.pid, 0)
        self.status = status
        self.wall_s = time.perf_counter() - self.t0
        self._kill_group()  # whatever it left running (worker processes) goes with it
        return True

    def _kill_group(self) -> None:
        try:
            os.killpg(self.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass


def run_in_child(fn: Callable[[], int], workdir: str, time_limit_s: float,
                 memory_bytes: int | None = DEFAULT_MEMORY_BYTES) -> tuple[int | None, bool, str]:
    """Run ``fn`` in a forked child; (exit code or None if killed, timed out, stderr)."""
    os.makedirs(workdir, exist_ok=True)
    r = _Running(fn, workdir, time_limit_s, memory_bytes)
    while not r.poll():
        time.sleep(0.02)
    rc = os.waitstatus_to_exitcode(r.status)
    return (None if rc < 0 else rc), r.timed_out, _read(os.path.join(workdir, "stderr.txt"))


def _read(path: str, limit: int = 200_000) -> str:
    try:
        with open(path, "rb") as f:
            return f.read()[-limit:].decode("utf-8", errors="replace")
    except OSError:
        return ""


def _leftovers(case: Case, rc: int | None) -> list[str]:
    bad = []
    for dirpath, _, files in os.walk(case.workdir):
        bad += [os.path.relpath(os.path.join(dirpath, f), case.workdir) for f in files if f.endswith(".tmp")]
    if rc not in (0, 1) or (rc == 1 and not case.exit_1_ok):
        bad += [os.path.relpath(p, case.workdir) for p in case.outputs if os.path.exists(p)]
    return sorted(bad)


def classify(case: Case, rc: int | None, timed_out: bool, sig: int | None, stderr: str,
             leftovers: Sequence[str]) -> str:
    """The outcome of one finished case (see the module docstring)."""
    if timed_out:
        return "hang"
    if sig is not None:
        return "crash"
    if "Traceback (most recent call last)" in stderr:
        return "traceback"
    if leftovers:
        return "half_written"
    if rc == 0:
        return "warning" if _WARNING.search(stderr) else "success"
    if rc == 1 and case.exit_1_ok:
        return "mismatch"
    if rc == 2:
        return "user_error" if len([ln for ln in stderr.splitlines() if ln.strip()]) == 1 else "noisy_error"
    return "bad_exit"


def _result(case: Case, r: _Running) -> CaseResult:
    code = os.waitstatus_to_exitcode(r.status)
    rc, sig = (None, -code) if code < 0 else (code, None)
    if r.timed_out:
        rc, sig = None, None
    stderr = _read(os.path.join(case.workdir, "stderr.txt"))
    left = _leftovers(case, rc) if not r.timed_out else []
    outcome = classify(case, rc, r.timed_out, sig, stderr, left)
    stdout_tail = "\n".join(_read(os.path.join(case.workdir, "stdout.txt"), 4000).splitlines()[-5:])
    return CaseResult(case, outcome, rc, r.wall_s, stderr, stdout_tail, sig, left)


def run_case(case: Case, run_cli: RunCli, time_limit_s: float = DEFAULT_TIME_LIMIT_S,
             memory_bytes: int | None = DEFAULT_MEMORY_BYTES) -> CaseResult:
    """Run one case in a forked child and judge it."""
    r = _Running(_entry_point(case, run_cli), case.workdir, time_limit_s, memory_bytes)
    while not r.poll():
        time.sleep(0.01)
    return _result(case, r)


def run_cases(cases: Iterable[Case], run_cli: RunCli, workers: int = 1,
              time_limit_s: float = DEFAULT_TIME_LIMIT_S,
              memory_bytes: int | None = DEFAULT_MEMORY_BYTES) -> Iterable[CaseResult]:
    """Run cases, ``workers`` children at a time; yields results as they finish (not in order)."""
    pending = iter(cases)
    running: list[tuple[Case, _Running]] = []
    exhausted = False
    while running or not exhausted:
        while not exhausted and len(running) < max(1, workers):
            case = next(pending, None)
            if case is None:
                exhausted = True
                break
            running.append((case, _Running(_entry_point(case, run_cli), case.workdir, time_limit_s, memory_bytes)))
        done = [(c, r) for c, r in running if r.poll()]
        for item in done:
            running.remove(item)
            yield _result(*item)
        if not done:
            time.sleep(0.01)


# -- campaigns -----------------------------------------------------------------------------------------------

def preload(kinds: Sequence[str]) -> None:
    """Import the entry points (and the heavy libraries they use) once, before any fork."""
    for kind in kinds:
        for module in MODULES[kind]:
            importlib.import_module(module)
    importlib.import_module("matplotlib")
    importlib.import_module("matplotlib").use("Agg")
    importlib.import_module("matplotlib.pyplot")


def prepare_seeds(folder: str, time_limit_s: float = 600.0) -> SeedInputs:
    """Write the seed inputs into ``folder`` from a child process (the parent stays free of threads)."""
    seeds = SeedInputs(os.path.abspath(folder))
    if seeds.complete():
        return seeds
    check_seed_folder(seeds.root)
    log_dir = tempfile.mkdtemp(prefix="fuzz-seeds-")
    try:
        rc, timed_out, err = run_in_child(lambda: (make_seed_inputs(folder), 0)[1], log_dir, time_limit_s)
    finally:
        shutil.rmtree(log_dir, ignore_errors=True)
    if rc != 0 or timed_out:
        tail = " | ".join(err.strip().splitlines()[-3:])
        raise FuzzError(f"could not write the seed inputs into {folder!r}: {'time limit' if timed_out else tail}")
    return seeds


class _Sanitizer:
    """Paths in what the report keeps: the work folder, the seeds, the repository and Python become short names."""

    def __init__(self, work: str, seeds: SeedInputs):
        py = os.path.dirname(os.path.dirname(os.__file__))
        pairs = [(seeds.root, "<seeds>"), (work, "<work>"), (sys.prefix, "<venv>"), (py, "<python>"),
                 (REPO_ROOT, "<repo>"), (tempfile.gettempdir(), "<tmp>"), (os.path.expanduser("~"), "<home>")]
        self.pairs = sorted(((os.path.abspath(a), b) for a, b in pairs if a and a != os.sep), key=lambda p: -len(p[0]))

    def __call__(self, text: str) -> str:
        for a, b in self.pairs:
            text = text.replace(a, b)
        return text


def _mutator_name(case: Case) -> str:
    if case.kind == "args":
        return f"{case.target}:{case.mutation.split(' ', 1)[0]}"
    return case.mutation.split(":", 1)[0]


def stderr_tail(stderr: str, lines: int = 12) -> list[str]:
    """The end of stderr; for a Python traceback its last frames and the exception line (not C++ frames)."""
    all_lines = stderr.splitlines()
    starts = [i for i, ln in enumerate(all_lines) if ln.startswith("Traceback (most recent call last)")]
    if not starts:
        return all_lines[-lines:]
    tb = all_lines[starts[-1]:]
    frames = [i for i, ln in enumerate(tb) if ln.startswith("  File ")]
    end = next((i for i in range(frames[-1] + 1 if frames else 1, len(tb)) if tb[i] and not tb[i].startswith(" ")),
               len(tb) - 1)
    keep = [ln for i in frames[-max(1, (lines - 2) // 2):] for ln in tb[i:i + 2]]
    return [tb[0], *keep, tb[end][:400]]


_FRAME = re.compile(r'^  File "(.*)", line \d+, in (\S+)')


def signature(res: CaseResult, clean: Callable[[str], str] = str) -> str:
    """What groups failures with one cause: the exception type and the innermost project frame of a
    traceback, else the outcome and the first stderr line with numbers blanked."""
    lines = res.stderr.splitlines()
    if res.outcome == "traceback":
        tb = stderr_tail(res.stderr, 40)
        frames = [m.groups() for m in map(_FRAME.match, tb) if m]
        own = [f for f in frames if os.path.isabs(f[0]) and f[0].startswith(REPO_ROOT + os.sep)
               and "/fuzzing/" not in f[0] and "/.venv/" not in f[0]] or frames
        exc = tb[-1].split(":", 1)[0] if tb else "?"
        where = f"{clean(own[-1][0])}:{own[-1][1]}" if own else "?"
        return f"{exc} in {where}"
    if res.outcome in ("hang", "crash"):
        return f"{res.outcome} in {res.case.module} ({_mutator_name(res.case)})"
    first = next((ln for ln in lines if ln.strip()), "")
    return f"{res.outcome}: " + re.sub(r"\d+", "N", clean(first))[:120]


def _example(res: CaseResult, clean: _Sanitizer, tail_lines: int) -> dict:
    c = res.case
    return {"kind": c.kind, "index": c.index, "seed": c.seed, "outcome": res.outcome, "rc": res.rc,
            "signal": res.signal,
            "module": c.module, "argv": [clean(a) for a in c.argv], "target": clean(c.target),
            "mutation": clean(c.mutation), "wall_s": round(res.wall_s, 2),
            "leftovers": res.leftovers, "stderr_tail": [clean(ln) for ln in stderr_tail(res.stderr, tail_lines)],
            "reproduce": f"python -m pipelines.fuzz --kind {c.kind} --seed {c.seed} --case {c.index}"}


def run_campaign(kinds: Sequence[str], cases: int, seed: int, run_cli: RunCli, *, work: str | None = None,
                 seeds_dir: str | None = None, workers: int = 1, time_limit_s: float = DEFAULT_TIME_LIMIT_S,
                 memory_bytes: int | None = DEFAULT_MEMORY_BYTES, keep_failures: str | None = None,
                 only_case: int | None = None, max_examples: int = 5, tail_lines: int = 12,
                 on_result: Callable[[CaseResult, int, int], None] | None = None, json_path: str | None = None,
                 ) -> dict:
    """Run ``cases`` cases of every kind in ``kinds`` (or only case ``only_case``); return (and write) the report.

    ``on_result(result, done, total)`` is called after every case; ``keep_failures`` keeps each failing case's
    folder (mutated inputs, outputs, ``case.json``) there.
    """
    bad = [k for k in kinds if k not in KINDS]
    if bad:
        raise FuzzError(f"unknown fuzz kind {bad[0]!r}; valid kinds: {', '.join(KINDS)}, all")
    if only_case is None and (isinstance(cases, bool) or not isinstance(cases, int) or cases < 1):
        raise FuzzError(f"--cases must be a positive integer, got {cases!r}")
    if only_case is not None and only_case < 0:
        raise FuzzError(f"--case must be >= 0, got {only_case}")
    if not time_limit_s > 0 or workers < 1:
        raise FuzzError(f"the time limit must be > 0 and --workers >= 1, got {time_limit_s}, {workers}")
    own_work = work is None
    work = os.path.abspath(work or tempfile.mkdtemp(prefix="fuzz-"))
    os.makedirs(work, exist_ok=True)
    t_start = time.perf_counter()
    try:
        seeds = prepare_seeds(seeds_dir or os.path.join(work, "seeds"))
        preload(kinds)
        clean = _Sanitizer(work, seeds)
        report = {"seed": seed, "cases_per_kind": 1 if only_case is not None else cases, "workers": workers,
                  "time_limit_s": time_limit_s, "outcomes": list(OUTCOMES), "failures": list(FAILURES),
                  "seed_inputs_sha256": seeds.sha256, "kinds": {}}
        indices = [only_case] if only_case is not None else list(range(cases))
        total, done = len(indices) * len(kinds), 0
        for kind in kinds:
            t_kind = time.perf_counter()
            counts = dict.fromkeys(OUTCOMES, 0)
            by_mutator: dict[str, dict[str, int]] = {}
            failures: list[CaseResult] = []
            signatures: dict[str, dict] = {}
            walls: list[float] = []

            def make(kind=kind):
                for i in indices:
                    yield build_case(kind, seeds, seed, i, os.path.join(work, "cases", kind, str(i)))

            for res in run_cases(make(), run_cli, workers, time_limit_s, memory_bytes):
                counts[res.outcome] += 1
                walls.append(res.wall_s)
                m = by_mutator.setdefault(_mutator_name(res.case), {})
                m[res.outcome] = m.get(res.outcome, 0) + 1
                if res.failed:
                    failures.append(res)
                    sig = signatures.setdefault(signature(res, clean), {"count": 0, "cases": []})
                    sig["count"] += 1
                    sig["cases"] = sorted([*sig["cases"], res.case.index])[:5]
                    if keep_failures:
                        _keep(res, keep_failures, clean)
                done += 1
                if on_result is not None:
                    on_result(res, done, total)
                shutil.rmtree(res.case.workdir, ignore_errors=True)
            failures.sort(key=lambda r: r.case.index)
            report["kinds"][kind] = {
                "cases": len(indices), "outcomes": counts, "failed": sum(counts[o] for o in FAILURES),
                "wall_s": round(time.perf_counter() - t_kind, 1),
                "case_wall_s": {"mean": round(sum(walls) / max(1, len(walls)), 3),
                                "max": round(max(walls, default=0.0), 2)},
                "by_mutator": dict(sorted(by_mutator.items())),
                "failure_signatures": dict(sorted(signatures.items(), key=lambda kv: -kv[1]["count"])),
                "first_failures": [_example(r, clean, tail_lines) for r in failures[:max_examples]],
            }
        totals = dict.fromkeys(OUTCOMES, 0)
        for k in report["kinds"].values():
            for o, n in k["outcomes"].items():
                totals[o] += n
        wall = time.perf_counter() - t_start
        report.update(totals=totals, failed=sum(totals[o] for o in FAILURES), wall_s=round(wall, 1),
                      cases_per_s=round(total / wall, 2) if wall > 0 else None)
        if json_path:
            write_json_atomic(json_path, report)
        return report
    finally:
        if own_work:
            shutil.rmtree(work, ignore_errors=True)


def _keep(res: CaseResult, folder: str, clean: _Sanitizer) -> None:
    c = res.case
    dst = os.path.join(folder, f"{c.kind}-{c.index}")
    shutil.rmtree(dst, ignore_errors=True)
    shutil.copytree(c.workdir, dst, symlinks=True)
    write_json_atomic(os.path.join(dst, "case.json"), {**_example(res, clean, 10_000),
                                                       "workdir": "<this folder>", "argv_raw": c.argv})
