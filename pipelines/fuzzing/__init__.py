"""Fuzzing the entry points with mutated real inputs: every user mistake must stay one stderr line + exit 2.

``mutators`` (byte flips, truncations, zeroed / duplicated / deleted chunks, swapped lines and MCAP records,
odd numbers and JSON values, all from an explicit Generator), ``seeds`` (the real inputs, written once by the
project's own writers), ``cases`` (the kinds: mcap, checkpoint, mesh, dataset, args) and ``runner`` (one case
in a forked child with a time limit; campaigns and their report). ``python -m pipelines.fuzz`` is the entry
point.
"""

from pipelines.fuzzing.cases import COMMANDS, KINDS, Case, build_case, case_rng
from pipelines.fuzzing.errors import FuzzError
from pipelines.fuzzing.mutators import mutate
from pipelines.fuzzing.runner import (
    DEFAULT_TIME_LIMIT_S,
    FAILURES,
    OUTCOMES,
    CaseResult,
    classify,
    prepare_seeds,
    run_campaign,
    run_case,
)
from pipelines.fuzzing.seeds import SeedInputs, make_seed_inputs

__all__ = ["COMMANDS", "DEFAULT_TIME_LIMIT_S", "FAILURES", "KINDS", "OUTCOMES", "Case", "CaseResult", "FuzzError",
           "SeedInputs", "build_case", "case_rng", "classify", "make_seed_inputs", "mutate", "prepare_seeds",
           "run_campaign", "run_case"]
