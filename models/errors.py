"""The project's exception hierarchy, shared by every floor.

Bad user input raises :class:`InputError` (the CLI exits 2 with one line); a failure during a run raises
:class:`RunError` (exit 1). Messages name the file, the field, the value and what was expected.
"""

from __future__ import annotations


class MpsError(Exception):
    """Base class of every error this project raises on purpose."""


class InputError(MpsError, ValueError):
    """User input (a scenario, a DEM, a flag) is missing, malformed or out of range."""

    def __init__(
        self,
        message: str,
        *,
        path: str | None = None,
        field: str | None = None,
        line: int | None = None,
    ) -> None:
        self.path = path
        self.field = field
        self.line = line
        where = ""
        if path is not None:
            where = f"{path}"
            if line is not None:
                where += f":{line}"
            where += ": "
        if field is not None:
            where += f"{field}: "
        super().__init__(f"{where}{message}")


class ScenarioError(InputError):
    """A scenario file violates the version-1 schema (SCENARIO.md)."""


class TerrainError(InputError):
    """A DEM cannot be read, has too many holes, or is not a numeric raster."""


class RunError(MpsError, RuntimeError):
    """A run failed after its input was accepted (CLI exit status 1)."""


class PhysicsError(RunError):
    """The physics diverged (NaN, instability warnings); the message names the body."""


class PlanningError(RunError):
    """A planner found no path or an allocation could not be made."""


def checked_suffix(path, allowed, what: str, error: type[InputError] = InputError) -> str:
    """The lower-case suffix of ``path`` (a Path); raises ``error`` naming it unless in ``allowed``."""
    suffix = path.suffix.lower()
    if suffix not in allowed:
        raise error(
            f"unsupported {what} suffix {path.suffix!r}; expected one of {list(allowed)}",
            path=str(path),
        )
    return suffix
