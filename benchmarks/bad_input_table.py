"""Print the issue-9 battery as a Markdown table: case x backend -> outcome.

Usage::

    python benchmarks/bad_input_table.py [--raw] [backend ...]

Runs every case of ``tests/test_bad_input.py`` against the given (default: all
available) backends, each case in its own child process, and prints one row per
case.  ``ok`` marks a correct outcome (a mesh of the right volume, or the
expected TetpipeError subclass); anything else is flagged ``FAIL``.  ``--raw``
meshes with ``check=False`` and a 30 s timeout instead: what the backends do when
the shared validation is skipped (outcomes only, not judged).
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

import test_bad_input as battery  # noqa: E402

import tetpipe as tp  # noqa: E402


def _raw(out: dict) -> str:
    if out["kind"] == "mesh":
        return f"mesh, volume {out['volume']:.6g}" + (" INVALID" if out["valid"] else "")
    if out["kind"] == "error":
        return f"{out['cls']}: {out['message'].splitlines()[0][:70]}"
    return f"{out['kind'].upper()} {out.get('cls', '')} {out['message'][:70]}"


def main(argv: list[str]) -> int:
    raw = "--raw" in argv
    backends = [a for a in argv if a != "--raw"] or tp.backends.available()
    pairs = [(c, b) for c in battery.CASES for b in backends]
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="bad-input-") as tmp:
        out = battery.run_cases(pairs, Path(tmp), check=not raw, timeout=30.0 if raw else battery.BACKEND_TIMEOUT)
    wall = time.perf_counter() - t0
    print("| case | " + " | ".join(backends) + " |")
    print("|---|" + "---|" * len(backends))
    bad = 0
    for case in battery.CASES:
        cells = []
        for b in backends:
            if raw:
                cells.append(_raw(out[(case, b)]).replace("|", "/"))
                continue
            ok, text = battery.judge(case, b, out[(case, b)])
            bad += not ok
            cells.append(("ok: " if ok else "**FAIL**: ") + text.replace("|", "/"))
        print(f"| {case} | " + " | ".join(cells) + " |")
    if raw:
        print(f"\n(check=False) {wall:.0f} s wall time")
        return 0
    print(f"\n{len(pairs) - bad}/{len(pairs)} correct; {wall:.0f} s wall time")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
