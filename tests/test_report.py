"""The demo report: a tiny ``tetpipe demo`` run, its HTML loaded in headless Chromium.

The page carries a small script that, on window load, writes into
``document.body.dataset`` how many images it has and how many failed to decode
(``naturalWidth == 0``); Chromium's ``--dump-dom`` gives the DOM after it ran.
A screenshot is taken too (``report-screenshot.png`` beside the report).
"""

from __future__ import annotations

import base64
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import meshio
import pytest

import tetpipe as tp

MODELS = ("cube", "c-magnet", "capacitor")  # the fast ones; every section of the report still appears


def _chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        path = shutil.which(name)
        if path:
            return path
    return None


def chromium(*args: str, profile: Path) -> subprocess.CompletedProcess[str]:
    exe = _chromium()
    if exe is None:
        pytest.skip("headless Chromium is not installed (scripts/setup.sh installs Debian's `chromium`)")
    cmd = [
        exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync",
        f"--user-data-dir={profile}", *args,
    ]  # fmt: skip
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120)


def dom_image_check(page: Path, profile: Path) -> dict[str, str]:
    """The ``data-*`` attributes the page's load script set on <body>."""
    r = chromium("--virtual-time-budget=5000", "--dump-dom", page.resolve().as_uri(), profile=profile)
    body = re.search(r"<body([^>]*)>", r.stdout)
    assert body, f"no <body> in the dumped DOM: {r.stdout[:300]!r} {r.stderr[-500:]!r}"
    return dict(re.findall(r'data-([a-z-]+)="([^"]*)"', body.group(1)))


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("demo") / "out"
    r = subprocess.run(
        [sys.executable, "-m", "tetpipe", "demo", "--tiny", "--models", ",".join(MODELS), "--out", str(out)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().endswith("report.html")
    return out


def test_demo_writes_everything(report: Path) -> None:
    html = (report / "report.html").read_text()
    md = (report / "report.md").read_text()
    summary = json.loads((report / "summary.json").read_text())
    assert [m["name"] for m in summary["models"]] == list(MODELS)
    assert all(m["error"] is None for m in summary["models"])
    for name in MODELS:
        plc = tp.poly.read_poly(report / "poly" / f"{name}.poly")
        assert plc.n_facets >= 6
        raw = meshio.read(report / "meshes" / f"{name}-raw.vtu")
        assert len(raw.cells_dict["tetra"]) == summary["models"][[m["name"] for m in summary["models"]].index(name)]["levels"][0]["n_tets"]
        assert (report / "meshes" / f"{name}-fine.vtu").exists()
        for kind in ("raw-cut", "refined-cut", "aspect", "dihedral"):
            assert f"figures/{name}-{kind}.png" in md
            assert (report / "figures" / f"{name}-{kind}.png").read_bytes()[:4] == b"\x89PNG"
    for fig in ("meshing-time", "capacitor-sections", "capacitor-convergence", "capacitor-adapted-sections",
                "capacitor-adapted-cut"):
        assert f"figures/{fig}.png" in md
    # each finest mesh optimized: the table, and no angle worse than before
    assert "## Optimization of the finest meshes" in md
    for m in summary["models"]:
        o = m["check"]["optimize"]
        assert o["same_triangles"] and o["outside_after"] <= o["outside_before"]
        assert o["dihedral_after"][0] >= o["dihedral_before"][0] and o["dihedral_after"][1] <= o["dihedral_before"][1]
    # the paper's figures beside ours
    assert "1,788,145" in md and "5.9 – 166.7" in md and "(3,251)" in md
    # ONE self-contained page: every image inline, nothing fetched from anywhere
    srcs = re.findall(r'<img[^>]*\ssrc="([^"]*)"', html)
    assert len(srcs) == len(summary["figures"]) >= 14
    assert all(s.startswith("data:image/png;base64,") for s in srcs)
    assert not re.search(r'(src|href)="(https?:|file:|//)', html)
    for s in srcs:
        assert base64.b64decode(s.split(",", 1)[1])[:8] == b"\x89PNG\r\n\x1a\n"


def test_report_in_headless_chromium(report: Path, tmp_path: Path) -> None:
    page = report / "report.html"
    n_img = len(re.findall(r"<img\s", page.read_text()))
    data = dom_image_check(page, tmp_path / "profile")
    assert data.get("images") == str(n_img), data
    assert data.get("broken-images") == "0", f"broken images: {data.get('broken-list')}"
    shot = report / "report-screenshot.png"
    r = chromium(f"--screenshot={shot}", "--window-size=1280,4000", page.resolve().as_uri(), profile=tmp_path / "profile")
    assert shot.exists(), r.stderr[-500:]
    from PIL import Image

    img = Image.open(shot).convert("L")
    assert img.size == (1280, 4000)
    lo, hi = img.getextrema()
    assert lo < 60 and hi > 240  # text and pictures on a white page, not a blank one


def test_the_image_check_can_fail(report: Path, tmp_path: Path) -> None:
    """A report with one corrupted image must be caught by the same check."""
    html = (report / "report.html").read_text()
    i = html.index("data:image/png;base64,") + len("data:image/png;base64,")
    bad = tmp_path / "bad.html"
    bad.write_text(html[:i] + "AAAA" + html[i + 4 + 4000 :])
    data = dom_image_check(bad, tmp_path / "profile")
    assert data.get("broken-images") == "1", data
