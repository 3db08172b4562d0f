"""MovingAI grid benchmark files: the ``.map`` occupancy format and the ``.scen`` problem lists.

Frame (SCENARIO.md "Frames and cells"): a ``.map`` line ``r`` is grid row ``r`` and its character
``c`` is column ``c``; a ``.scen`` row's ``(x, y)`` is ``(col, row)``. MovingAI draws line 0 at the
top of the picture, but the planning grid puts row 0 at the *south* edge, so a map shows up mirrored
north-south in our plots. Planning results (lengths, reachability) do not depend on that choice.

Characters: ``.``, ``G`` (ground) and ``S`` (swamp, passable as in the benchmarks) are free; ``@``,
``O``, ``T`` (trees) and ``W`` (water) are blocked. Any other character is an error.

References: Sturtevant 2012, "Benchmarks for Grid-Based Pathfinding", IEEE TCIAIG 4(2).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from models.errors import ScenarioError

FREE_CHARS = frozenset(".GS")
BLOCKED_CHARS = frozenset("@OTW")
_BLOCKED_LUT = np.zeros(256, dtype=bool)
_BLOCKED_LUT[[ord(ch) for ch in BLOCKED_CHARS]] = True


@dataclass(frozen=True)
class MovingAIMap:
    """A parsed ``.map`` file.

    Attributes:
        blocked: (height, width) bool, True where the character is blocked; row r = file line r.
        name: file name.
        path: where it was read from (None when parsed from text).
    """

    blocked: np.ndarray
    name: str
    path: Path | None = None

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols) = (height, width)."""
        return self.blocked.shape  # type: ignore[return-value]


@dataclass(frozen=True)
class ScenRow:
    """One ``.scen`` problem: start and goal as grid (row, col), and the published optimal octile length.

    ``optimal_length`` is in cells (8-connected, diagonals sqrt 2, no corner cutting).
    """

    bucket: int
    map_name: str
    width: int
    height: int
    start: tuple[int, int]
    goal: tuple[int, int]
    optimal_length: float


def _fail(path: str, message: str, *, field: str | None = None, line: int | None = None) -> ScenarioError:
    return ScenarioError(message, path=path, field=field, line=line)


def parse_map_text(text: str, *, source: str = "<map>") -> MovingAIMap:
    """Parse the text of a ``.map`` file; ``source`` names it in errors."""
    lines = text.splitlines()
    header: dict[str, str] = {}
    i = 0
    while i < len(lines) and lines[i].strip().lower() != "map":
        parts = lines[i].split()
        if len(parts) == 2:
            header[parts[0].lower()] = parts[1]
        elif lines[i].strip():
            raise _fail(source, f"expected a header line 'key value' or 'map', got {lines[i]!r}", line=i + 1)
        i += 1
    if i == len(lines):
        raise _fail(source, "no 'map' line: expected the header 'type octile / height H / width W / map'")
    for key in ("height", "width"):
        if key not in header:
            raise _fail(source, f"header has no '{key}' line", field=key)
        if not header[key].isdigit() or int(header[key]) < 1:
            raise _fail(source, f"expected a positive integer, got {header[key]!r}", field=key)
    if "type" in header and header["type"].lower() != "octile":
        raise _fail(source, f"expected map type 'octile', got {header['type']!r}", field="type")
    height, width = int(header["height"]), int(header["width"])
    body = lines[i + 1 : i + 1 + height]
    if len(body) != height:
        raise _fail(
            source, f"header says height {height} but the file has {len(body)} map lines", field="height"
        )
    allowed = FREE_CHARS | BLOCKED_CHARS
    blocked = np.zeros((height, width), dtype=bool)
    for r, row in enumerate(body):
        row = row.rstrip("\r\n")
        if len(row) != width:
            raise _fail(
                source, f"map line {r} has {len(row)} characters, expected width {width}", line=i + 2 + r
            )
        bad = set(row) - allowed
        if bad:
            raise _fail(
                source,
                f"map line {r} has unknown characters {sorted(bad)}; expected free "
                f"{sorted(FREE_CHARS)} or blocked {sorted(BLOCKED_CHARS)}",
                line=i + 2 + r,
            )
        blocked[r] = _BLOCKED_LUT[np.frombuffer(row.encode("ascii"), dtype=np.uint8)]
    blocked.setflags(write=False)
    return MovingAIMap(blocked, Path(source).name)


def load_map(path: str | Path) -> MovingAIMap:
    """Read a ``.map`` file; any problem raises :class:`ScenarioError` naming the file (and line)."""
    p = Path(path)
    m = parse_map_text(_read(p, "ascii", "map"), source=str(p))
    return MovingAIMap(m.blocked, p.name, p)


def parse_scen_text(text: str, *, source: str = "<scen>") -> tuple[ScenRow, ...]:
    """Parse the text of a ``.scen`` file (``version 1`` then tab-separated rows of 9 columns)."""
    lines = text.splitlines()
    rows: list[ScenRow] = []
    start = 0
    if lines and lines[0].strip().lower().startswith("version"):
        start = 1
    for k in range(start, len(lines)):
        raw = lines[k]
        if not raw.strip():
            continue
        parts = raw.split("\t") if "\t" in raw else raw.split()
        if len(parts) != 9:
            raise _fail(
                source,
                f"expected 9 tab-separated columns (bucket, map, width, height, start_x, "
                f"start_y, goal_x, goal_y, optimal_length), got {len(parts)}",
                line=k + 1,
            )
        try:
            bucket, w, h, sx, sy, gx, gy = (int(parts[j]) for j in (0, 2, 3, 4, 5, 6, 7))
            opt = float(parts[8])
        except ValueError:
            raise _fail(
                source,
                f"expected integers in columns 1, 3-8 and a number in column 9, got {raw!r}",
                line=k + 1,
            ) from None
        if not (0 <= sx < w and 0 <= gx < w and 0 <= sy < h and 0 <= gy < h):
            raise _fail(
                source, f"start ({sx}, {sy}) or goal ({gx}, {gy}) outside the {w}x{h} map", line=k + 1
            )
        rows.append(ScenRow(bucket, parts[1], w, h, (sy, sx), (gy, gx), opt))
    return tuple(rows)


def load_scen(path: str | Path) -> tuple[ScenRow, ...]:
    """Read a ``.scen`` file; any problem raises :class:`ScenarioError` naming the file and line."""
    p = Path(path)
    return parse_scen_text(_read(p, "utf-8", "scenario"), source=str(p))


def _read(p: Path, encoding: str, what: str) -> str:
    """The text of the MovingAI ``what`` (map, scenario) file ``p``; ScenarioError naming it if unreadable."""
    try:
        return p.read_text(encoding=encoding)
    except FileNotFoundError:
        raise _fail(str(p), f"MovingAI {what} file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise _fail(str(p), f"cannot read MovingAI {what} ({exc})") from None


def write_map_text(blocked: np.ndarray) -> str:
    """Render a bool grid as ``.map`` text ('@' blocked, '.' free); row r becomes map line r."""
    b = np.asarray(blocked, dtype=bool)
    if b.ndim != 2:
        raise ValueError(f"blocked must be a 2-D bool grid, got shape {b.shape}")
    body = "\n".join("".join("@" if v else "." for v in row) for row in b)
    return f"type octile\nheight {b.shape[0]}\nwidth {b.shape[1]}\nmap\n{body}\n"
