"""Compare two run summaries (``mps run`` / ``mps sim`` summary.json) with the wall-clock fields left out.

A restructuring that leaves behaviour unchanged gives the same summary for the same scenario and seed;
only the wall-clock measurements differ. Left out wherever they appear (any depth): ``wall_time_s``,
``wall_s``, ``real_time_factor``, ``timing_s`` (wall seconds per section), ``render_worker_busy_s`` and
``render_worker_cpu_s``.

    python -m scripts.compare_summaries BEFORE/summary.json AFTER/summary.json [--ignore KEY ...]

``--ignore KEY`` leaves out one more key (e.g. ``command`` for two validation.json files written to
different folders). Works on any two JSON files (validation.json too).

Prints ``same`` (exit 0) or one line per difference, ``path: before != after`` (exit 1); exit 2 when a
file is missing or not JSON.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

WALL_KEYS = frozenset(
    {"wall_time_s", "wall_s", "real_time_factor", "timing_s", "render_worker_busy_s", "render_worker_cpu_s"}
)
"""Keys whose values are wall-clock measurements (never the same twice)."""


def strip_wall(doc: Any, ignore: frozenset[str] = WALL_KEYS) -> Any:
    """``doc`` without the keys in ``ignore`` (default: :data:`WALL_KEYS`), at any depth."""
    if isinstance(doc, dict):
        return {k: strip_wall(v, ignore) for k, v in doc.items() if k not in ignore}
    if isinstance(doc, list):
        return [strip_wall(v, ignore) for v in doc]
    return doc


def differences(a: Any, b: Any, path: str = "") -> list[str]:
    """Every place where ``a`` and ``b`` differ, as ``path: a != b`` lines (dict keys in sorted order)."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b), key=str):
            sub = f"{path}.{k}" if path else str(k)
            if k not in a or k not in b:
                out.append(
                    f"{sub}: {'absent' if k not in a else json.dumps(a[k])} != "
                    f"{'absent' if k not in b else json.dumps(b[k])}"
                )
            else:
                out += differences(a[k], b[k], sub)
        return out
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        out = []
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            out += differences(x, y, f"{path}[{i}]")
        return out
    return [] if a == b else [f"{path}: {json.dumps(a)} != {json.dumps(b)}"]


def compare_files(before: Path, after: Path, ignore: frozenset[str] = frozenset()) -> list[str]:
    """The differences between two summary files, wall-clock keys and ``ignore`` left out."""
    docs = []
    for p in (before, after):
        docs.append(strip_wall(json.loads(Path(p).read_text(encoding="utf-8")), WALL_KEYS | ignore))
    return differences(docs[0], docs[1])


def main(argv: list[str] | None = None) -> int:
    """CLI: print ``same`` or the differences."""
    ap = argparse.ArgumentParser(prog="compare_summaries", description=__doc__.splitlines()[0])
    ap.add_argument("before", type=Path)
    ap.add_argument("after", type=Path)
    ap.add_argument("--ignore", action="append", default=[], metavar="KEY", help="one more key to leave out")
    args = ap.parse_args(argv)
    try:
        diffs = compare_files(args.before, args.after, frozenset(args.ignore))
    except (OSError, ValueError) as exc:
        print(f"compare_summaries: {exc}", file=sys.stderr)
        return 2
    if not diffs:
        print("same")
        return 0
    print("\n".join(diffs))
    return 1


if __name__ == "__main__":
    sys.exit(main())
