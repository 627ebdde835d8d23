"""Process trees from ``/proc`` (the kill test, and ``benchmarks/peers.py``'s row timeout)."""

from __future__ import annotations

import os


def descendants(pid: int) -> list[int]:
    """Live descendant process ids of `pid` (from /proc), zombies excluded; empty without /proc."""
    kids: dict[int, list[int]] = {}
    try:
        names = os.listdir("/proc")
    except OSError:
        return []
    for d in names:
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if fields[0] != "Z":
            kids.setdefault(int(fields[1]), []).append(int(d))
    out, stack = [], [pid]
    while stack:
        for k in kids.get(stack.pop(), []):
            out.append(k)
            stack.append(k)
    return out
