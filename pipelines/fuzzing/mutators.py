"""Byte- and text-level mutations of real input files, every choice drawn from an explicit numpy Generator.

Each mutator is ``f(data: bytes, rng) -> (mutated: bytes, description: str)``; the description says exactly
what was done (offsets, lengths, values) so a failing case can be read without rerunning it. The same bytes
and the same Generator state give the same mutation.
"""

from __future__ import annotations

import json
import re
import struct
from collections.abc import Callable, Sequence

import numpy as np

Mutator = Callable[[bytes, np.random.Generator], tuple[bytes, str]]

# Values a number in a file (or a flag) is replaced by: the edges of what parsers and arithmetic survive.
EXTREME_NUMBERS = ("0", "-0", "-1", "1", "-7", "nan", "NaN", "inf", "-inf", "1e308", "-1e308", "1e-320",
                   "3.5", "2147483648", "-2147483649", "9223372036854775808", "99999999999999999999999",
                   "1e999", "0x10", "", "1,5", "١٢")
EXTREME_JSON = (None, True, False, 0, -1, 3.5, 1e308, 2**63, -(2**31), "", "x", "nan", [], {}, [1, 2], {"a": 1})
_NUMBER = re.compile(rb"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


def _span(n: int, rng: np.random.Generator, max_len: int | None = None) -> tuple[int, int]:
    """A random (offset, length) inside ``n`` bytes, length at most ``max_len`` (default n // 8, >= 1)."""
    max_len = max(1, min(n, max_len if max_len is not None else max(1, n // 8)))
    length = int(rng.integers(1, max_len + 1))
    return int(rng.integers(0, n - length + 1)), length


def flip_bytes(data: bytes, rng: np.random.Generator) -> tuple[bytes, str]:
    """XOR 1-8 random bytes with a random non-zero value."""
    if not data:
        return data, "flip: empty input"
    buf = bytearray(data)
    k = int(rng.integers(1, 9))
    pos = sorted(int(p) for p in rng.integers(0, len(buf), size=k))
    for p in pos:
        buf[p] ^= int(rng.integers(1, 256))
    return bytes(buf), f"flip {k} byte(s) at {','.join(map(str, pos))}"


def flip_bits(data: bytes, rng: np.random.Generator) -> tuple[bytes, str]:
    """Flip one random bit (the smallest corruption)."""
    if not data:
        return data, "bitflip: empty input"
    buf = bytearray(data)
    p, bit = int(rng.integers(0, len(buf))), int(rng.integers(0, 8))
    buf[p] ^= 1 << bit
    return bytes(buf), f"flip bit {bit} of byte {p}"


def truncate(data: bytes, rng: np.random.Generator) -> tuple[bytes, str]:
    """Cut the file at a random offset (0 keeps nothing)."""
    cut = int(rng.integers(0, max(1, len(data))))
    return data[:cut], f"truncate at {cut}/{len(data)}"


def zero_chunk(data: bytes, rng: np.random.Generator) -> tuple[bytes, str]:
    """Overwrite a random run of bytes with zeros."""
    if not data:
        return data, "zero: empty input"
    off, n = _span(len(data), rng)
    return data[:off] + bytes(n) + data[off + n:], f"zero {n} byte(s) at {off}"


def duplicate_chunk(data: bytes, rng: np.random.Generator) -> tuple[bytes, str]:
    """Repeat a random run of bytes right after itself."""
    if not data:
        return data, "duplicate: empty input"
    off, n = _span(len(data), rng)
    return data[:off + n] + data[off:off + n] + data[off + n:], f"duplicate {n} byte(s) at {off}"


def delete_chunk(data: bytes, rng: np.random.Generator) -> tuple[bytes, str]:
    """Remove a random run of bytes."""
    if not data:
        return data, "delete: empty input"
    off, n = _span(len(data), rng)
    return data[:off] + data[off + n:], f"delete {n} byte(s) at {off}"


def swap_lines(data: bytes, rng: np.random.Generator) -> tuple[bytes, str]:
    """Swap two lines (or drop one, or repeat one) of a text file."""
    lines = data.split(b"\n")
    if len(lines) < 2:
        return truncate(data, rng)
    i, j = (int(v) for v in rng.choice(len(lines), size=2, replace=False))
    op = int(rng.integers(0, 3))
    if op == 0:
        lines[i], lines[j] = lines[j], lines[i]
        what = f"swap lines {i + 1} and {j + 1}"
    elif op == 1:
        del lines[i]
        what = f"drop line {i + 1}"
    else:
        lines.insert(j, lines[i])
        what = f"copy line {i + 1} before line {j + 1}"
    return b"\n".join(lines), what


def mutate_number(data: bytes, rng: np.random.Generator) -> tuple[bytes, str]:
    """Replace 1-3 numbers written in the file with extreme values (NaN, inf, huge, negative, empty...)."""
    found = list(_NUMBER.finditer(data))
    if not found:
        return flip_bytes(data, rng)
    k = min(len(found), int(rng.integers(1, 4)))
    picks = sorted((int(i) for i in rng.choice(len(found), size=k, replace=False)), reverse=True)
    out, what = data, []
    for i in picks:
        m = found[i]
        new = EXTREME_NUMBERS[int(rng.integers(0, len(EXTREME_NUMBERS)))].encode()
        out = out[:m.start()] + new + out[m.end():]
        what.append(f"{m.group().decode(errors='replace')!s}->{new.decode()!r}@{m.start()}")
    return out, "numbers " + ", ".join(reversed(what))


def mutate_json_value(data: bytes, rng: np.random.Generator) -> tuple[bytes, str]:
    """Parse the JSON, set one random value (at any depth) to an odd one of another type; re-serialise."""
    try:
        obj = json.loads(data)
    except (ValueError, UnicodeDecodeError):
        return mutate_number(data, rng)
    paths: list[tuple] = []

    def walk(o, path):
        paths.append(path)
        if isinstance(o, dict):
            for k, v in o.items():
                walk(v, (*path, k))
        elif isinstance(o, list):
            for i, v in enumerate(o):
                walk(v, (*path, i))

    walk(obj, ())
    path = paths[int(rng.integers(0, len(paths)))]
    new = EXTREME_JSON[int(rng.integers(0, len(EXTREME_JSON)))]
    op = "set" if path else "replace"
    if not path:
        obj = new
    else:
        parent = obj
        for p in path[:-1]:
            parent = parent[p]
        if isinstance(parent, dict) and rng.random() < 0.25:
            del parent[path[-1]]
            op, new = "delete", None
        else:
            parent[path[-1]] = new
    text = json.dumps(obj, allow_nan=True)
    where = "/".join(map(str, path)) or "<root>"
    return text.encode(), f"json {op} {where}" + ("" if op == "delete" else f" = {new!r}")


# -- MCAP records --------------------------------------------------------------------------------------------

_MCAP_MAGIC = b"\x89MCAP0\r\n"


def mcap_record_spans(data: bytes) -> list[tuple[int, int, int]]:
    """(offset, length, opcode) of the top-level records of an MCAP file, up to the first one that does not fit."""
    spans = []
    off = len(_MCAP_MAGIC) if data.startswith(_MCAP_MAGIC) else 0
    while off + 9 <= len(data):
        op = data[off]
        (n,) = struct.unpack_from("<Q", data, off + 1)
        if off + 9 + n > len(data):
            break
        spans.append((off, 9 + n, op))
        off += 9 + n
    return spans


def swap_records(data: bytes, rng: np.random.Generator) -> tuple[bytes, str]:
    """MCAP: swap two top-level records, drop one or repeat one (falls back to lines for text)."""
    spans = mcap_record_spans(data)
    if len(spans) < 3:
        return swap_lines(data, rng)
    i, j = sorted(int(v) for v in rng.choice(len(spans), size=2, replace=False))
    (oi, ni, pi), (oj, nj, pj) = spans[i], spans[j]
    a, b = data[oi:oi + ni], data[oj:oj + nj]
    op = int(rng.integers(0, 3))
    if op == 0:
        out = data[:oi] + b + data[oi + ni:oj] + a + data[oj + nj:]
        what = f"swap records {i} (op 0x{pi:02x}) and {j} (op 0x{pj:02x})"
    elif op == 1:
        out = data[:oi] + data[oi + ni:]
        what = f"drop record {i} (op 0x{pi:02x})"
    else:
        out = data[:oj + nj] + a + data[oj + nj:]
        what = f"repeat record {i} (op 0x{pi:02x}) after record {j}"
    return out, what


def corrupt_record_length(data: bytes, rng: np.random.Generator) -> tuple[bytes, str]:
    """MCAP: overwrite one record's 8-byte length with an odd value (0, 1, huge, off by one)."""
    spans = mcap_record_spans(data)
    if not spans:
        return flip_bytes(data, rng)
    i = int(rng.integers(0, len(spans)))
    off, n, op = spans[i]
    new = [0, 1, n - 10, n - 8, n, 2**31, 2**63 - 1, 2**64 - 1][int(rng.integers(0, 8))]
    out = data[:off + 1] + struct.pack("<Q", new) + data[off + 9:]
    return out, f"record {i} (op 0x{op:02x}) length {n - 9} -> {new}"


_ODD_FLOATS = (float("nan"), float("inf"), float("-inf"), 0.0, -0.0, 1e30, -1e30, 3.4e38, 1e-40)


def mutate_float32(data: bytes, rng: np.random.Generator) -> tuple[bytes, str]:
    """Overwrite 1-4 aligned little-endian float32 values with NaN, inf, huge, denormal or zero."""
    n = len(data) // 4
    if n == 0:
        return flip_bytes(data, rng)
    buf = bytearray(data)
    k = int(rng.integers(1, 5))
    what = []
    for i in sorted(int(i) for i in rng.integers(0, n, size=k)):
        v = _ODD_FLOATS[int(rng.integers(0, len(_ODD_FLOATS)))]
        buf[4 * i:4 * i + 4] = struct.pack("<f", v)
        what.append(f"{v:g}@{4 * i}")
    return bytes(buf), "float32 " + ", ".join(what)


def mutate_safetensors_header(data: bytes, rng: np.random.Generator) -> tuple[bytes, str]:
    """safetensors: change one value of the JSON header (dtype, shape, offsets, metadata) and re-pack it.

    The header length is rewritten to match (or, one time in four, left as it was)."""
    if len(data) < 8:
        return truncate(data, rng)
    (n,) = struct.unpack_from("<Q", data, 0)
    if not 2 <= n <= len(data) - 8:
        return flip_bytes(data, rng)
    header, what = mutate_json_value(data[8:8 + n], rng)
    keep = rng.random() < 0.25
    length = n if keep else len(header)
    return struct.pack("<Q", length) + header + data[8 + n:], f"header {what}" + (" (old length kept)" if keep else "")


BINARY: dict[str, Mutator] = {"flip": flip_bytes, "bitflip": flip_bits, "truncate": truncate, "zero": zero_chunk,
                              "duplicate": duplicate_chunk, "delete": delete_chunk}
TEXT: dict[str, Mutator] = {**BINARY, "lines": swap_lines, "numbers": mutate_number}
JSON: dict[str, Mutator] = {**TEXT, "json": mutate_json_value}
MCAP: dict[str, Mutator] = {**BINARY, "records": swap_records, "length": corrupt_record_length}
FLOATS: dict[str, Mutator] = {**BINARY, "float32": mutate_float32}
SAFETENSORS: dict[str, Mutator] = {**FLOATS, "header": mutate_safetensors_header, "numbers": mutate_number}
ALL: dict[str, Mutator] = {**JSON, **MCAP, **SAFETENSORS}


def mutate(data: bytes, rng: np.random.Generator, mutators: dict[str, Mutator] | Sequence[str] = BINARY,
           weights: dict[str, float] | None = None) -> tuple[bytes, str]:
    """Apply one mutator chosen by ``rng`` from ``mutators`` (optionally weighted); returns (bytes, "name: what")."""
    table = mutators if isinstance(mutators, dict) else {k: ALL[k] for k in mutators}
    names = sorted(table)
    p = None
    if weights:
        w = np.array([float(weights.get(n, 1.0)) for n in names])
        p = w / w.sum()
    name = names[int(rng.choice(len(names), p=p))]
    out, what = table[name](data, rng)
    return out, f"{name}: {what}"
