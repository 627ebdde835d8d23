"""One progress bar for studies and sweeps (tqdm when installed, shown only on a terminal by default)."""

from __future__ import annotations

import sys
from typing import Any


def progress_bar(total: int, enabled: bool | None, desc: str, unit: str) -> Any:
    """A tqdm bar, or None when disabled (default: when stderr is a terminal) or tqdm is missing."""
    if enabled is None:
        enabled = sys.stderr.isatty()
    if not enabled:
        return None
    try:
        from tqdm.auto import tqdm
    except ImportError:  # pragma: no cover - tqdm is in the viz extra
        return None
    return tqdm(total=total, desc=desc, unit=unit, leave=False)
