"""Registries: the one list of what exists (scenes, platforms, input sources, export formats,
benches), which CLI choices, config validation, the analysis and the tests all read.

An entry is registered once, beside the code it names; adding a scene is one file plus one
``register`` line. Entries are looked up by name, and an unknown name is a one-line
``UsageError`` that lists the known ones.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Generic, TypeVar

from plant.errors import UsageError

T = TypeVar("T")


class Registry(Generic[T]):
    """Names to entries, in registration order."""

    def __init__(self, what: str) -> None:
        self.what = what  # "scene", "platform", ... for error messages
        self._entries: dict[str, T] = {}

    def register(self, name: str, entry: T) -> T:
        """Add ``entry`` under ``name``; a second entry of the same name is a bug."""
        if name in self._entries:
            raise ValueError(f"{self.what} {name!r} is registered twice")
        self._entries[name] = entry
        return entry

    def names(self) -> tuple[str, ...]:
        return tuple(self._entries)

    def get(self, name: str) -> T:
        try:
            return self._entries[name]
        except KeyError:
            raise UsageError(
                f"unknown {self.what} {name!r} (known: {', '.join(self._entries)})"
            ) from None

    def items(self) -> Iterator[tuple[str, T]]:
        return iter(self._entries.items())

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)
