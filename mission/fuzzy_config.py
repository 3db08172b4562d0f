"""The Mamdani traversability model as data: fuzzy variables, their trapezoid sets and the rules.

:class:`FuzzyConfig` is the one model both evaluators of :mod:`mission.fuzzy` read; it loads from
and saves to TOML/JSON (``--fuzzy-config``). Sets are trapezoids ``(a, b, c, d)`` (a triangle is
``(a, b, c)``); defaults are the calibrated break points of docs/calibration.md.
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from models.errors import InputError

Sets = tuple[tuple[str, tuple[float, float, float, float]], ...]


def _trap(points: Any, where: str) -> tuple[float, float, float, float]:
    """Normalise 3 (triangle) or 4 (trapezoid) break points to a non-decreasing 4-tuple."""
    try:
        pts = [float(p) for p in points]
    except (TypeError, ValueError) as exc:
        raise InputError(f"expected 3 or 4 numbers, got {points!r}", field=where) from exc
    if len(pts) == 3:
        pts = [pts[0], pts[1], pts[1], pts[2]]
    if len(pts) != 4 or not all(math.isfinite(p) for p in pts):
        raise InputError(
            f"expected 3 (triangle) or 4 (trapezoid) finite numbers, got {points!r}", field=where
        )
    if any(pts[i] > pts[i + 1] for i in range(3)):
        raise InputError(f"break points must be non-decreasing, got {points!r}", field=where)
    return (pts[0], pts[1], pts[2], pts[3])


@dataclass(frozen=True)
class FuzzyVariable:
    """One linguistic variable: its universe [lo, hi] (in ``unit``) and named trapezoid sets."""

    name: str
    unit: str
    universe: tuple[float, float]
    sets: Sets

    def __post_init__(self) -> None:
        lo, hi = (float(v) for v in self.universe)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise InputError(
                f"universe must be [lo, hi] with lo < hi, got {self.universe!r}", field=self.name
            )
        object.__setattr__(self, "universe", (lo, hi))
        if not self.sets:
            raise InputError("at least one set is needed", field=f"{self.name}.sets")
        norm = tuple((str(n), _trap(p, f"{self.name}.{n}")) for n, p in self.sets)
        if len({n for n, _ in norm}) != len(norm):
            raise InputError(f"set names repeat: {[n for n, _ in norm]}", field=f"{self.name}.sets")
        object.__setattr__(self, "sets", norm)

    @property
    def names(self) -> tuple[str, ...]:
        """Set names in order."""
        return tuple(n for n, _ in self.sets)

    @property
    def cap(self) -> float:
        """Largest break point inside the universe: above it every membership is constant."""
        pts = [p for _, trap in self.sets for p in trap if p < self.universe[1]]
        return max([self.universe[0], *pts])


def _default_slope() -> FuzzyVariable:
    return FuzzyVariable(
        "slope",
        "deg",
        (0.0, 90.0),
        (
            ("flat", (0.0, 0.0, 10.5, 18.0)),
            ("sloped", (10.5, 18.0, 28.0, 35.0)),
            ("steep", (28.0, 35.0, 90.0, 90.0)),
        ),
    )


def _default_roughness() -> FuzzyVariable:
    return FuzzyVariable(
        "roughness",
        "m",
        (0.0, 2.0),
        (
            ("flat", (0.0, 0.0, 0.11, 0.19)),
            ("medium", (0.11, 0.19, 0.19, 0.30)),
            ("rough", (0.19, 0.30, 2.0, 2.0)),
        ),
    )


def _default_tau() -> FuzzyVariable:
    return FuzzyVariable(
        "tau",
        "1",
        (0.0, 1.0),
        (
            ("very_low", (0.0, 0.1, 0.1, 0.2)),
            ("low", (0.1, 0.3, 0.3, 0.5)),
            ("medium", (0.3, 0.5, 0.5, 0.7)),
            ("high", (0.5, 0.7, 0.7, 0.9)),
            ("very_high", (0.8, 0.9, 0.9, 1.0)),
        ),
    )


#: The nine default rules (slope set, roughness set, tau set): monotone, steep is always very_low.
DEFAULT_RULES: tuple[tuple[str, str, str], ...] = (
    ("flat", "flat", "very_high"),
    ("flat", "medium", "high"),
    ("flat", "rough", "low"),
    ("sloped", "flat", "high"),
    ("sloped", "medium", "medium"),
    ("sloped", "rough", "low"),
    ("steep", "flat", "very_low"),
    ("steep", "medium", "very_low"),
    ("steep", "rough", "very_low"),
)


@dataclass(frozen=True)
class FuzzyConfig:
    """The Mamdani model: input/output sets, rules and the numerical settings of both evaluators.

    Defaults: the slope and roughness break points were tuned on the physics UGV (docs/calibration.md;
    ``python -m scripts.calibrate_traversability --img-dir docs/img``, 610 trials, held-out ROC AUC
    0.93 of the route's min tau against success): slope flat/sloped/steep break at 10.5-18 and
    28-35 degrees (the UGV climbs 30 deg ramps and fails from about 32-35 deg), roughness
    flat/medium/rough at 11-19 and 19-30 cm of 3x3 height spread (on 1 m cells the 3x3 spread of a
    plane of slope s is 0.82 tan s metres, so these also grade slope); tau has five triangles on [0, 1].
    ``samples`` is the number of points of each scikit-fuzzy universe (break points are added to it);
    ``table_steps`` the lookup-table node spacing (degrees, metres) of the fast path.
    """

    slope: FuzzyVariable = field(default_factory=_default_slope)
    roughness: FuzzyVariable = field(default_factory=_default_roughness)
    tau: FuzzyVariable = field(default_factory=_default_tau)
    rules: tuple[tuple[str, str, str], ...] = DEFAULT_RULES
    no_fire_tau: float = 0.0
    samples: int = 1001
    table_steps: tuple[float, float] = (0.02, 0.0001)

    def __post_init__(self) -> None:
        rules = tuple(tuple(str(v) for v in r) for r in self.rules)
        object.__setattr__(self, "rules", rules)
        for i, rule in enumerate(rules):
            if len(rule) != 3:
                raise InputError(
                    f"expected [slope_set, roughness_set, tau_set], got {list(rule)}",
                    field=f"rules[{i}]",
                )
            for var, name in zip((self.slope, self.roughness, self.tau), rule, strict=True):
                if name not in var.names:
                    raise InputError(
                        f"unknown {var.name} set {name!r}; expected one of {list(var.names)}",
                        field=f"rules[{i}]",
                    )
        if not 0.0 <= self.no_fire_tau <= 1.0:
            raise InputError(f"expected a value in [0, 1], got {self.no_fire_tau!r}", field="no_fire_tau")
        if int(self.samples) < 11:
            raise InputError(
                f"expected at least 11 samples per universe, got {self.samples!r}", field="samples"
            )
        steps = tuple(float(s) for s in self.table_steps)
        if len(steps) != 2 or not all(math.isfinite(s) and s > 0 for s in steps):
            raise InputError(
                f"expected two positive steps [deg, m], got {self.table_steps!r}",
                field="table_steps",
            )
        object.__setattr__(self, "table_steps", steps)

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (the layout :meth:`from_dict` and the TOML/JSON files use)."""

        def var(v: FuzzyVariable) -> dict[str, Any]:
            return {
                "unit": v.unit,
                "universe": list(v.universe),
                "sets": {n: list(p) for n, p in v.sets},
            }

        d = asdict(self)
        d.update(slope=var(self.slope), roughness=var(self.roughness), tau=var(self.tau))
        d["rules"] = [list(r) for r in self.rules]
        d["table_steps"] = list(self.table_steps)
        return d

    @classmethod
    def from_dict(cls, data: dict[str, Any], *, source: str = "<dict>") -> FuzzyConfig:
        """Build from plain data; missing keys keep their defaults, unknown keys are refused."""
        known = {"slope", "roughness", "tau", "rules", "no_fire_tau", "samples", "table_steps"}
        extra = sorted(set(data) - known)
        if extra:
            raise InputError(f"unknown key(s) {extra}; expected some of {sorted(known)}", path=source)
        base = cls()
        kwargs: dict[str, Any] = {}
        for name in ("slope", "roughness", "tau"):
            if name in data:
                raw = data[name]
                if not isinstance(raw, dict) or not isinstance(raw.get("sets"), dict):
                    raise InputError(
                        "expected a table with `sets` (name = [a, b, c(, d)])",
                        path=source,
                        field=name,
                    )
                extra_v = sorted(set(raw) - {"unit", "universe", "sets"})
                if extra_v:
                    raise InputError(f"unknown key(s) {extra_v}", path=source, field=name)
                default: FuzzyVariable = getattr(base, name)
                kwargs[name] = FuzzyVariable(
                    name,
                    str(raw.get("unit", default.unit)),
                    tuple(raw.get("universe", default.universe)),
                    tuple((n, tuple(p)) for n, p in raw["sets"].items()),
                )
        for name in ("rules", "no_fire_tau", "samples", "table_steps"):
            if name in data:
                kwargs[name] = data[name]
        if "rules" in kwargs:
            kwargs["rules"] = tuple(tuple(r) for r in kwargs["rules"])
        try:
            return cls(**kwargs)
        except InputError as exc:
            raise InputError(str(exc), path=source) from exc

    @classmethod
    def from_file(cls, path: str | Path) -> FuzzyConfig:
        """Load a ``.toml`` or ``.json`` file with the :meth:`to_dict` layout."""
        p = Path(path)
        if p.suffix.lower() not in (".toml", ".json"):
            raise InputError(f"expected a .toml or .json file, got suffix {p.suffix!r}", path=str(p))
        try:
            text = p.read_text()
        except OSError as exc:
            raise InputError(f"cannot read fuzzy config: {exc.strerror}", path=str(p)) from exc
        try:
            if p.suffix.lower() == ".toml":
                data = tomllib.loads(text)
            elif p.suffix.lower() == ".json":
                data = json.loads(text)
            else:
                raise InputError(f"expected a .toml or .json file, got suffix {p.suffix!r}", path=str(p))
        except (tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
            raise InputError(f"not valid {p.suffix[1:]}: {exc}", path=str(p)) from exc
        return cls.from_dict(data, source=str(p))
