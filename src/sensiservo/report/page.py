"""A self-contained HTML page: inline style and script, every image and video a file beside it.

The reports (``report.html`` of ``run``, ``campaign`` and ``suite``) are read from disk
without a server and must fetch nothing from the internet, so the page references only
relative paths (:func:`rel`) and carries its own CSS.

>>> html = document("t", [section("Results", table(["a", "b"], [[1, "<x>"]]))])
>>> "<td>&lt;x&gt;</td>" in html and "http" not in html
True
"""

from __future__ import annotations

import html as _html
import json
import os
from collections.abc import Iterable
from pathlib import Path

__all__ = ["esc", "rel", "table", "image", "flipbook", "section", "details", "document", "write_page", "Raw"]

_CSS = """
body { font-family: system-ui, -apple-system, 'Segoe UI', sans-serif; margin: 1.5em auto; max-width: 1400px; padding: 0 1em; color: #222; }
h1 { font-size: 1.6em; } h2 { border-bottom: 1px solid #ccc; padding-bottom: .2em; margin-top: 1.6em; } h3 { margin-bottom: .3em; }
table { border-collapse: collapse; margin: .6em 0; font-size: .92em; }
th, td { border: 1px solid #ccc; padding: .25em .6em; text-align: right; }
th { background: #f1f1f1; } td.l, th.l { text-align: left; }
tr.paper td { color: #777; } td.ok { background: #d9f2d9; } td.bad { background: #f7d4d4; }
figure { display: inline-block; margin: .4em .8em .8em 0; vertical-align: top; }
figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: .85em; color: #555; max-width: 800px; }
.grid2 figure { width: 48%; } .grid4 figure { width: 23.5%; }
code, pre { background: #f6f6f6; padding: .1em .3em; font-size: .9em; }
pre { padding: .6em; overflow-x: auto; }
.meta td { text-align: left; }
"""


class Raw(str):
    """Markup that :func:`table` puts in a cell as it is (already escaped)."""


def esc(x) -> str:
    return x if isinstance(x, Raw) else _html.escape(str(x))


def rel(path: Path, base: Path) -> str:
    """``path`` relative to the folder ``base``, with forward slashes (a URL path)."""
    return Path(os.path.relpath(Path(path), Path(base))).as_posix()


def table(header: list[str], rows: Iterable[list], row_class=None, cell_class=None, left: int = 1) -> str:
    """A table; the first ``left`` columns are left-aligned. ``row_class(i, row)`` and
    ``cell_class(i, j, value)`` may give a CSS class (or None)."""
    th = "".join(f'<th class="l">{esc(h)}</th>' if j < left else f"<th>{esc(h)}</th>" for j, h in enumerate(header))
    body = []
    for i, r in enumerate(rows):
        rc = row_class(i, r) if row_class else None
        tds = []
        for j, v in enumerate(r):
            cls = [c for c in ("l" if j < left else None, cell_class(i, j, v) if cell_class else None) if c]
            tds.append(f'<td class="{" ".join(cls)}">{esc(v)}</td>' if cls else f"<td>{esc(v)}</td>")
        body.append(f'<tr class="{rc}">' + "".join(tds) + "</tr>" if rc else "<tr>" + "".join(tds) + "</tr>")
    return f"<table><thead><tr>{th}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def image(src: str, caption: str = "", width: int | None = None) -> str:
    w = f' style="width:{width}px"' if width else ""
    return f'<figure{w}><a href="{esc(src)}"><img src="{esc(src)}" alt="{esc(caption or src)}" loading="lazy"></a><figcaption>{esc(caption)}</figcaption></figure>'


def flipbook(frames: list[str], caption: str = "", links: dict[str, str] | None = None, fps: float = 2.0, gif: str | None = None) -> str:
    """An animation of the image files ``frames``: the first shown, a play/pause button and a
    slider to step through them (a few lines of inline script; without script, the first
    frame). ``gif``: an animated image instead, when there are no frames. ``links``: files
    offered under it (``{"MP4": path}``)."""
    more = " ".join(f'<a href="{esc(p)}">{esc(k)}</a>' for k, p in (links or {}).items())
    if not frames:
        media = f'<img src="{esc(gif)}" alt="{esc(caption)}">' if gif else ""
        return f"<figure>{media}<figcaption>{esc(caption)} {more}</figcaption></figure>"
    data = esc(json.dumps(frames))
    return (
        f'<figure class="flipbook" data-frames="{data}" data-fps="{fps:g}"><img src="{esc(frames[0])}" alt="{esc(caption)}">'
        f'<div><button type="button">play</button> <input type="range" min="0" max="{len(frames) - 1}" value="0" step="1"> '
        f'<span>frame 1/{len(frames)}</span></div><figcaption>{esc(caption)} {more}</figcaption></figure>'
    )


_FLIPBOOK_JS = """
document.querySelectorAll('figure.flipbook').forEach(function (fig) {
  var frames = JSON.parse(fig.dataset.frames), img = fig.querySelector('img'), btn = fig.querySelector('button'),
      range = fig.querySelector('input'), label = fig.querySelector('span'), k = 0, timer = null;
  function show(i) { k = i; img.src = frames[k]; range.value = k; label.textContent = 'frame ' + (k + 1) + '/' + frames.length; }
  range.addEventListener('input', function () { show(parseInt(range.value, 10)); });
  btn.addEventListener('click', function () {
    if (timer) { clearInterval(timer); timer = null; btn.textContent = 'play'; return; }
    btn.textContent = 'pause';
    timer = setInterval(function () { show((k + 1) % frames.length); }, 1000 / parseFloat(fig.dataset.fps));
  });
});
"""


def section(title: str, *parts: str, level: int = 2, ident: str | None = None) -> str:
    i = f' id="{esc(ident)}"' if ident else ""
    return f"<section{i}><h{level}>{esc(title)}</h{level}>{''.join(parts)}</section>"


def details(summary: str, *parts: str) -> str:
    return f"<details><summary>{esc(summary)}</summary>{''.join(parts)}</details>"


def document(title: str, parts: list[str]) -> str:
    return (
        f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>{esc(title)}</title>'
        f"<style>{_CSS}</style></head><body><h1>{esc(title)}</h1>\n" + "\n".join(parts) + f"\n<script>{_FLIPBOOK_JS}</script>\n</body></html>\n"
    )


def write_page(path: Path, title: str, parts: list[str]) -> Path:
    Path(path).write_text(document(title, parts), encoding="utf-8")
    return Path(path)
