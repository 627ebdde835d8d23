"""A small report writer: one document, written as self-contained HTML and as Markdown.

A :class:`Document` is a list of blocks (headings, paragraphs, tables, images,
code).  :meth:`Document.to_html` gives ONE page with every PNG embedded as a
base64 ``data:`` URI, inline CSS and a tiny script that, on window load, counts
the images that failed to decode and writes the result into
``document.body.dataset`` (``images``, ``brokenImages``, ``brokenList``), so a
headless browser can check the page with ``--dump-dom``.
:meth:`Document.to_markdown` references the PNG files by relative path.

>>> from tetpipe.report import Document
>>> doc = Document("demo")
>>> doc.heading("Models")
>>> doc.table(["model", "tets"], [["cube", "6"]])
>>> print(doc.to_markdown())
# demo
<BLANKLINE>
## Models
<BLANKLINE>
| model | tets |
|---|---|
| cube | 6 |
<BLANKLINE>
"""

from __future__ import annotations

import base64
import html
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ._io import atomic_write
from .errors import OptionError

__all__ = ["Document", "Figure", "parse_markdown_table"]

_CSS = """
body { font-family: -apple-system, "Segoe UI", Roboto, "Helvetica Neue", Arial, sans-serif;
       max-width: 1180px; margin: 0 auto; padding: 1.5em 2em 4em; color: #1d1d1f; line-height: 1.45; }
h1 { font-size: 1.9em; border-bottom: 2px solid #4C72B0; padding-bottom: .2em; }
h2 { font-size: 1.45em; margin-top: 2.2em; border-bottom: 1px solid #ddd; padding-bottom: .15em; }
h3 { font-size: 1.15em; margin-top: 1.6em; }
table { border-collapse: collapse; margin: .8em 0 1.2em; font-size: .92em; }
th, td { border: 1px solid #ccc; padding: .3em .6em; }
th { background: #eef2f8; text-align: center; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
caption { caption-side: top; text-align: left; font-weight: 600; padding-bottom: .3em; }
figure { margin: 1em 0; display: inline-block; vertical-align: top; }
figure img { max-width: 100%; height: auto; border: 1px solid #e5e5e5; }
figcaption { font-size: .88em; color: #555; max-width: 100%; }
.row { display: flex; flex-wrap: wrap; gap: 1em; align-items: flex-start; }
.row figure { flex: 1 1 420px; max-width: 100%; }
pre { background: #f6f8fa; padding: .8em 1em; overflow-x: auto; font-size: .85em; }
code { background: #f2f2f2; padding: 0 .25em; border-radius: 3px; }
.note { color: #555; font-size: .92em; }
.err { color: #a40000; }
"""

# writes the image check into the DOM (read by tests through chromium --dump-dom)
_SCRIPT = """
window.addEventListener("load", function () {
  var imgs = Array.prototype.slice.call(document.images);
  var bad = imgs.filter(function (i) { return !i.complete || !(i.naturalWidth > 0); });
  document.body.dataset.images = String(imgs.length);
  document.body.dataset.brokenImages = String(bad.length);
  document.body.dataset.brokenList = bad.map(function (i) { return i.alt; }).join("|");
});
"""

_NUM = re.compile(r"^[\s+\-–~<>=]*[\d.,]+(e[+-]?\d+)?\s*(%|s|MB|pF|°)?(\s*\(.*\))?$", re.IGNORECASE)


def _inline(text: str) -> str:
    """HTML of a line of text: escaped, with `code` spans and **bold**."""
    out = []
    for i, part in enumerate(str(text).split("`")):
        esc = html.escape(part)
        if i % 2:
            out.append(f"<code>{esc}</code>")
        else:
            out.append(re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", esc))
    return "".join(out)


def parse_markdown_table(text: str) -> tuple[list[str], list[list[str]]]:
    """(header, rows) of a GitHub-style Markdown table (the first table in `text`)."""
    lines = [ln.strip() for ln in str(text).splitlines() if ln.strip().startswith("|")]
    if len(lines) < 2:
        raise OptionError("no Markdown table found (expected a header line and a |---| line)")

    def cells(ln: str) -> list[str]:
        return [c.strip() for c in ln.strip().strip("|").split("|")]

    header = cells(lines[0])
    rows = [cells(ln) for ln in lines[2:]]
    return header, rows


@dataclass
class Figure:
    """A PNG: its bytes, the file name the Markdown refers to, alt text and caption."""

    data: bytes
    name: str  #: path relative to the report, e.g. ``figures/c-magnet-cut.png``
    alt: str
    caption: str = ""


@dataclass
class Document:
    """A report: add blocks in order, then :meth:`write` (or :meth:`to_html` / :meth:`to_markdown`)."""

    title: str
    blocks: list[tuple[str, Any]] = field(default_factory=list)

    # ------------------------------------------------------------------ building
    def heading(self, text: str, level: int = 2) -> None:
        """A section heading (level 2 or 3; the title is level 1)."""
        self.blocks.append(("heading", (int(level), str(text))))

    def paragraph(self, text: str, *, kind: str = "") -> None:
        """A paragraph; `code` and **bold** are honoured.  `kind`: ``""``, ``"note"`` or ``"err"``."""
        self.blocks.append(("paragraph", (str(text), kind)))

    def bullets(self, items: Sequence[str]) -> None:
        """A bulleted list."""
        self.blocks.append(("bullets", [str(x) for x in items]))

    def code(self, text: str) -> None:
        """A preformatted block (e.g. a command's output)."""
        self.blocks.append(("code", str(text)))

    def table(self, header: Sequence[str], rows: Sequence[Sequence[Any]], caption: str = "") -> None:
        """A table; cells are shown with ``str``; numeric-looking cells are right-aligned in HTML."""
        self.blocks.append(("table", ([str(h) for h in header], [[str(c) for c in r] for r in rows], str(caption))))

    def markdown_table(self, text: str, caption: str = "") -> None:
        """A table given as Markdown text (e.g. ``RefineStudy.to_markdown()``); text after it becomes a note."""
        header, rows = parse_markdown_table(text)
        self.table(header, rows, caption)
        rest = [ln.strip() for ln in str(text).splitlines() if ln.strip() and not ln.strip().startswith("|")]
        if rest:
            self.paragraph(" ".join(rest), kind="note")

    def figure(self, fig: Figure | Sequence[Figure]) -> None:
        """One image, or several side by side (one row in HTML)."""
        figs = [fig] if isinstance(fig, Figure) else list(fig)
        for f in figs:
            if not f.data.startswith(b"\x89PNG\r\n\x1a\n"):
                raise OptionError(f"figure {f.name!r} is not a PNG")
        self.blocks.append(("figures", figs))

    @property
    def figures(self) -> list[Figure]:
        """Every figure, in order."""
        return [f for kind, b in self.blocks if kind == "figures" for f in b]

    # ------------------------------------------------------------------ output
    def to_markdown(self) -> str:
        """The document as Markdown; images refer to ``Figure.name`` (relative paths)."""
        out = [f"# {self.title}", ""]
        for kind, b in self.blocks:
            if kind == "heading":
                out += ["#" * b[0] + " " + b[1], ""]
            elif kind == "paragraph":
                out += [("> " if b[1] == "err" else "") + b[0], ""]
            elif kind == "bullets":
                out += [f"- {x}" for x in b] + [""]
            elif kind == "code":
                out += ["```", b.rstrip("\n"), "```", ""]
            elif kind == "table":
                header, rows, caption = b
                if caption:
                    out += [f"**{caption}**", ""]
                out.append("| " + " | ".join(header) + " |")
                out.append("|" + "---|" * len(header))
                out += ["| " + " | ".join(c.replace("|", "\\|") for c in r) + " |" for r in rows]
                out.append("")
            elif kind == "figures":
                for f in b:
                    out.append(f"![{f.alt}]({f.name})")
                    if f.caption:
                        out += ["", f"*{f.caption}*"]
                    out.append("")
        return "\n".join(out)

    def to_html(self) -> str:
        """ONE self-contained HTML page: CSS inline, images as base64 data URIs."""
        out = [
            "<!DOCTYPE html>",
            '<html lang="en"><head><meta charset="utf-8">',
            '<meta name="viewport" content="width=device-width, initial-scale=1">',
            f"<title>{html.escape(self.title)}</title>",
            f"<style>{_CSS}</style>",
            f"<script>{_SCRIPT}</script>",
            "</head><body>",
            f"<h1>{_inline(self.title)}</h1>",
        ]
        for kind, b in self.blocks:
            if kind == "heading":
                level = min(max(b[0], 2), 4)
                anchor = re.sub(r"[^a-z0-9]+", "-", b[1].lower()).strip("-")
                out.append(f'<h{level} id="{anchor}">{_inline(b[1])}</h{level}>')
            elif kind == "paragraph":
                cls = f' class="{b[1]}"' if b[1] else ""
                out.append(f"<p{cls}>{_inline(b[0])}</p>")
            elif kind == "bullets":
                out.append("<ul>" + "".join(f"<li>{_inline(x)}</li>" for x in b) + "</ul>")
            elif kind == "code":
                out.append(f"<pre>{html.escape(b)}</pre>")
            elif kind == "table":
                header, rows, caption = b
                t = ["<table>"]
                if caption:
                    t.append(f"<caption>{_inline(caption)}</caption>")
                t.append("<thead><tr>" + "".join(f"<th>{_inline(h)}</th>" for h in header) + "</tr></thead><tbody>")
                for r in rows:
                    cells = []
                    for j, c in enumerate(r):
                        num = j > 0 and bool(_NUM.match(c.replace("**", "")))
                        cells.append(f'<td class="num">{_inline(c)}</td>' if num else f"<td>{_inline(c)}</td>")
                    t.append("<tr>" + "".join(cells) + "</tr>")
                t.append("</tbody></table>")
                out.append("".join(t))
            elif kind == "figures":
                inner = []
                for f in b:
                    uri = "data:image/png;base64," + base64.b64encode(f.data).decode("ascii")
                    cap = f"<figcaption>{_inline(f.caption)}</figcaption>" if f.caption else ""
                    inner.append(f'<figure><img src="{uri}" alt="{html.escape(f.alt, quote=True)}">{cap}</figure>')
                out.append('<div class="row">' + "".join(inner) + "</div>" if len(inner) > 1 else inner[0])
        out.append("</body></html>")
        return "\n".join(out)

    def write(self, folder: str | os.PathLike[str], stem: str = "report") -> tuple[Path, Path]:
        """Write ``<stem>.html``, ``<stem>.md`` and the figures' PNGs into `folder` (each atomically).

        Returns
        -------
        (html_path, md_path)
        """
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        for f in self.figures:
            target = folder / f.name
            target.parent.mkdir(parents=True, exist_ok=True)
            with atomic_write(target, "wb") as fh:
                fh.write(f.data)
        html_path, md_path = folder / f"{stem}.html", folder / f"{stem}.md"
        with atomic_write(html_path, "w", encoding="utf-8") as fh:
            fh.write(self.to_html())
        with atomic_write(md_path, "w", encoding="utf-8") as fh:
            fh.write(self.to_markdown())
        return html_path, md_path
