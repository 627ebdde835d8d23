"""The one suffix table of :mod:`tetpipe.io` (as meshio's ``_helpers``): suffix -> (format, reader, writer)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

Reader = Callable[..., Any]
Writer = Callable[..., Any]

#: suffix (lower case, with the dot) -> (format name, reader, writer)
REGISTRY: dict[str, tuple[str, Reader | None, Writer | None]] = {}


def register_format(name: str, suffixes: Sequence[str], reader: Reader | None, writer: Writer | None) -> None:
    """Claim `suffixes` (with the dot) for a format's `reader` and `writer`."""
    for s in suffixes:
        REGISTRY[s.lower()] = (name, reader, writer)
