"""Reading a TOML input file with errors that name the file, the dotted key and its line.

:class:`TomlReader` checks tables against their allowed keys and reads typed values (numbers with
bounds, integers, strings, names of a :class:`models.registry.Registry`, fixed-length vectors); every
refusal is one :class:`models.errors.InputError` (a ``ScenarioError`` by default) with the line of the
key. :func:`read_text` and :func:`parse_toml` turn a missing, binary or malformed file into one such
line too. The scenario loader (:mod:`mission.scenario`) and the sweep spec read through it.
"""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path
from typing import Any

from models.errors import InputError, ScenarioError
from models.registry import Registry


class TomlReader:
    """Check TOML tables against their allowed keys; keep the file text for line numbers.

    Args:
        path: the file named in errors (``<scenario>`` for text built in code).
        text: the TOML text, for line numbers.
        tables: the names of the file's tables (``terrain``, ``agents``): a dotted key that starts
            with one of them is looked up in that table, any other in the top level.
        error: the exception type :meth:`fail` makes.
    """

    def __init__(
        self,
        path: str,
        text: str,
        tables: frozenset[str] = frozenset(),
        error: type[InputError] = ScenarioError,
    ) -> None:
        self.path = path
        self.lines = text.splitlines()
        self.tables = tables
        self.error = error

    def line_of(self, key: str) -> int | None:
        """Line (1-based) of a dotted ``key`` such as ``agents[1].speed``; None if not found.

        The table part (``agents[1]``: the second ``[[agents]]`` header; ``terrain``: the
        ``[terrain]`` header) selects the section, then the leaf key is looked up inside it; a key
        missing from its section gives the section's header line. Keys written as dotted keys or
        inline tables fall back to the first line that assigns the leaf anywhere.
        """
        m = re.fullmatch(r"(?:(\w+)(?:\[(\d+)\])?)(?:\.(\w+))?(?:\[\d+\])?", key)
        if m is None:
            return None
        head, index, leaf = m.group(1), m.group(2), m.group(3)
        header = re.compile(r"^\s*\[(\[)?\s*([\w.\"-]+)\s*\]")
        if leaf is None and head not in self.tables:
            table, leaf = None, head  # a top-level key such as ``seed``
        else:
            table = head
        assign = re.compile(rf'^\s*"?{re.escape(leaf)}"?\s*=') if leaf else None
        want = int(index) if index is not None else 0
        current: str | None = None
        seen: dict[str, int] = {}
        start = None
        for i, line in enumerate(self.lines, start=1):
            h = header.match(line)
            if h:
                current = h.group(2).strip('"')
                seen[current] = seen.get(current, -1) + 1
                if start is not None:
                    break  # left the wanted section without finding the leaf
                if table is not None and current == table and seen[current] == want:
                    start = i
                    if assign is None:
                        return i
                continue
            in_section = (table is None and current is None) or start is not None
            if in_section and assign is not None and assign.match(line):
                return i
        if start is not None:
            return start
        if assign is not None:
            for i, line in enumerate(self.lines, start=1):
                if assign.match(line):
                    return i
        return None

    def fail(self, key: str, message: str) -> InputError:
        """The error about dotted ``key`` (not raised here): file, key, line and ``message``."""
        return self.error(message, path=self.path, field=key, line=self.line_of(key))

    def table(self, data: Any, key: str, allowed: set[str]) -> dict[str, Any]:
        """The table ``data`` at ``key`` ({} when absent); an unknown key or a non-table is an error."""
        if data is None:
            return {}
        if not isinstance(data, dict):
            raise self.fail(key, f"expected a table, got {type(data).__name__} {data!r}")
        for k in data:
            if k not in allowed:
                raise self.fail(
                    f"{key}.{k}" if key else k,
                    f"unknown key {k!r}; expected one of {sorted(allowed)}",
                )
        return data

    def number(self, d: dict, key: str, prefix: str, default: Any, *, lo=None, hi=None, lo_open=False):
        """A finite number ``d[key]`` (``default`` when absent) within ``[lo, hi]`` (``lo_open``: > lo)."""
        v = d.get(key, default)
        name = f"{prefix}.{key}" if prefix else key
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self.fail(name, f"expected a number, got {v!r}")
        v = float(v)
        if v != v or v in (float("inf"), float("-inf")):
            raise self.fail(name, f"expected a finite number, got {v!r}")
        if lo is not None and (v < lo or (lo_open and v == lo)):
            raise self.fail(name, f"expected a value {'>' if lo_open else '>='} {lo}, got {v!r}")
        if hi is not None and v > hi:
            raise self.fail(name, f"expected a value <= {hi}, got {v!r}")
        return v

    def integer(self, d: dict, key: str, prefix: str, default: Any, *, lo=None):
        """An integer ``d[key]`` (``default`` when absent), at least ``lo``."""
        v = d.get(key, default)
        name = f"{prefix}.{key}" if prefix else key
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.fail(name, f"expected an integer, got {v!r}")
        if lo is not None and v < lo:
            raise self.fail(name, f"expected an integer >= {lo}, got {v!r}")
        return v

    def string(self, d: dict, key: str, prefix: str, default: Any, choices=None):
        """A non-empty string ``d[key]`` (``default`` when absent), one of ``choices`` when given."""
        v = d.get(key, default)
        name = f"{prefix}.{key}" if prefix else key
        if not isinstance(v, str) or not v:
            raise self.fail(name, f"expected a non-empty string, got {v!r}")
        if choices is not None and v not in choices:
            raise self.fail(name, f"expected one of {list(choices)}, got {v!r}")
        return v

    def name(self, d: dict, key: str, prefix: str, default: str, registry: Registry, names=None) -> str:
        """A string that must be a name of ``registry`` (``names``: the subset allowed here)."""
        v = self.string(d, key, prefix, default)
        allowed = registry.names() if names is None else tuple(names)
        if v not in allowed:
            raise self.fail(f"{prefix}.{key}" if prefix else key, registry.message(v, allowed))
        return v

    def vector(self, v: Any, name: str, n: int, *, integer: bool = False) -> tuple:
        """``v`` as a tuple of ``n`` finite numbers (or integers); ``name`` is its dotted key."""
        kind = "integers" if integer else "numbers"
        ok = isinstance(v, list) and len(v) == n
        if ok:
            for x in v:
                if isinstance(x, bool) or not isinstance(x, int if integer else (int, float)):
                    ok = False
        if not ok:
            raise self.fail(name, f"expected a list of {n} {kind}, got {v!r}")
        if not integer and not all(math.isfinite(x) for x in v):
            raise self.fail(name, f"expected a list of {n} finite numbers, got {v!r}")
        return tuple(int(x) for x in v) if integer else tuple(float(x) for x in v)

    def vectors(self, v: Any, name: str, n: int, *, integer: bool = False) -> tuple:
        """``v`` as a tuple of :meth:`vector` items, ``name[i]`` naming each."""
        if not isinstance(v, list):
            raise self.fail(
                name, f"expected a list of [{n} {'integers' if integer else 'numbers'}], got {v!r}"
            )
        return tuple(self.vector(x, f"{name}[{i}]", n, integer=integer) for i, x in enumerate(v))


def read_text(path: str | Path, what: str, error: type[InputError] = ScenarioError) -> str:
    """The text of a UTF-8 file; one-line ``error`` when it is missing, unreadable or binary."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise error(f"{what} not found", path=str(p)) from None
    except OSError as exc:
        raise error(f"cannot read the {what} ({exc.strerror or exc})", path=str(p)) from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(
            f"not a {what}: byte {exc.start} (0x{data[exc.start]:02x}) is not UTF-8 text; "
            "expected a TOML text file",
            path=str(p),
        ) from None


def parse_toml(text: str, src: str, error: type[InputError] = ScenarioError) -> dict[str, Any]:
    """``tomllib.loads(text)``; a syntax error becomes one-line ``error`` with the line of ``src``."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        m = re.search(r"line (\d+)", str(exc))
        raise error(f"not valid TOML ({exc})", path=src, line=int(m.group(1)) if m else None) from None
