r"""Whether closed-loop rounds collected again ended as before: every attempt of the new rows' rounds (seed, attempt,
outcome, the choosing critic's P) equals the old rows'. Exit 1 with the first difference if not.

    python docs/push/same_rows.py NEW.jsonl[,NEW2.jsonl] OLD.jsonl[,OLD2.jsonl]
"""

import json
import sys


def _rows(spec: str) -> list[tuple]:
    return sorted((r["seed"], r["attempt"], r["success"], round(r["quality"], 6))
                  for p in spec.split(",") if p for r in map(json.loads, open(p)))


def main(new_spec: str, old_spec: str) -> None:
    new = _rows(new_spec)
    seeds = {row[0] for row in new}
    old = [row for row in _rows(old_spec) if row[0] in seeds]
    if new != old:
        diff = next((a, b) for a, b in zip(new + [None] * len(old), old + [None] * len(new), strict=False) if a != b)
        sys.exit(f"the rounds ended otherwise: {len(new)} attempts against {len(old)}; first difference {diff}")
    print(f"{len(new)} attempts of {len(seeds)} rounds, as before")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__.strip().splitlines()[-1].strip())
    main(*sys.argv[1:])
