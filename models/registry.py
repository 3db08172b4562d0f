"""Registries by name that fail loudly: one :class:`Registry` per kind of named thing.

A registry maps names (in registration order) to entries: a function, a class, or a small frozen
dataclass of facts about the name. Looking up a name it does not hold raises the registry's error
type (an :class:`models.errors.InputError` unless told otherwise) with one line that names the kind,
the unknown name and the known names::

    unknown controller 'ppo'; expected one of ['astar', 'a2c', 'dqn', 'q', 'ga', 'greedy', 'random']

The registries of this project (each where the lowest floor that consults it can import it):

* DEM sources: :data:`models.sources.DEM_SOURCES`.
* Controllers and UGV bid estimators: :data:`mission.names.CONTROLLERS`,
  :data:`mission.names.UGV_ESTIMATORS` (names as data; policies and sim hold the implementations).
* Path estimators: :data:`mission.sampling.ESTIMATORS`.
* Policies: :data:`policies.policy.POLICIES`; observation variants: :data:`policies.env.OBSERVATIONS`;
  Gymnasium env ids: :data:`policies.registry.ENV_IDS`; terrain tile sources:
  :data:`policies.tiles.TILE_SOURCES`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Mapping
from typing import Generic, TypeVar

from models.errors import InputError, MpsError

T = TypeVar("T")


class Registry(Generic[T]):
    """Names of one kind mapped to their entries; an unknown name is an error listing the known ones.

    Args:
        kind: what the names name, for messages (``"controller"``, ``"DEM source"``).
        entries: initial ``name -> entry`` pairs, registered in their order.
        error: exception type raised for an unknown name; it is called with the message and, when it
            is an :class:`InputError`, ``field=``.
        field: the input field named in the error (an :class:`InputError`'s ``field``).
    """

    def __init__(
        self,
        kind: str,
        entries: Mapping[str, T] | None = None,
        *,
        error: type[MpsError] = InputError,
        field: str | None = None,
    ) -> None:
        self.kind = kind
        self.error_type = error
        self.field = field
        self._entries: dict[str, T] = {}
        for name, entry in (entries or {}).items():
            self.register(name, entry)

    def register(self, name: str, entry: T) -> T:
        """Add ``entry`` as ``name`` and return it; a name registered twice is a programming error."""
        if not isinstance(name, str) or not name:
            raise TypeError(f"a {self.kind} name must be a non-empty string, got {name!r}")
        if name in self._entries:
            raise ValueError(f"{self.kind} {name!r} is registered already")
        self._entries[name] = entry
        return entry

    def add(self, name: str) -> Callable[[T], T]:
        """Decorator form of :meth:`register`: ``@REGISTRY.add("name")``."""
        return lambda entry: self.register(name, entry)

    def names(self, where: Callable[[T], bool] | None = None) -> tuple[str, ...]:
        """The registered names in registration order; with ``where``, those whose entry passes it."""
        return tuple(n for n, e in self._entries.items() if where is None or where(e))

    def message(self, name: object, names: Iterable[str] | None = None) -> str:
        """The one-line refusal of ``name`` (``names``: the known names to list; default all)."""
        known = list(self.names() if names is None else names)
        return f"unknown {self.kind} {name!r}; expected one of {known}"

    def error(self, name: object, names: Iterable[str] | None = None) -> MpsError:
        """The exception :meth:`get` raises for ``name`` (not raised here)."""
        msg = self.message(name, names)
        if issubclass(self.error_type, InputError):
            return self.error_type(msg, field=self.field)
        return self.error_type(msg)

    def get(self, name: str) -> T:
        """The entry of ``name``; the registry's error (listing the known names) if there is none."""
        try:
            return self._entries[name]
        except (KeyError, TypeError):
            raise self.error(name) from None

    def check(self, name: str) -> str:
        """``name`` itself when it is registered; the registry's error otherwise."""
        self.get(name)
        return name

    def items(self) -> Iterator[tuple[str, T]]:
        """``(name, entry)`` pairs in registration order."""
        return iter(list(self._entries.items()))

    def __getitem__(self, name: str) -> T:
        return self.get(name)

    def __contains__(self, name: object) -> bool:
        return isinstance(name, str) and name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def __len__(self) -> int:
        return len(self._entries)

    def __repr__(self) -> str:
        return f"Registry({self.kind!r}, {list(self._entries)})"
