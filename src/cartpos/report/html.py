"""Turn a report's markdown into one self-contained HTML file (CommonMark, by markdown-it-py).

The markdown is rendered by :mod:`markdown_it` (CommonMark with GitHub tables), so whatever
CommonMark says holds: text in code spans is shown as it is (``-(x_next - r)**2`` stays
``**2``), a ``|`` inside a table cell is escaped with a backslash. Two renderer rules differ
from the default, so that the page makes no request of any kind (no external CSS, scripts,
fonts or images): images are read from disk and embedded as base64 ``data:`` URIs (a missing one is
named in its place), and links become their text followed by the address in parentheses.
"""

from __future__ import annotations

import base64
import html
import re
from pathlib import Path

from markdown_it import MarkdownIt

CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;max-width:1100px;
margin:2em auto;padding:0 1em;line-height:1.45;color:#222}
table{border-collapse:collapse;margin:0.8em 0;font-size:0.88em}
th,td{border:1px solid #ccc;padding:3px 6px;vertical-align:top;overflow-wrap:break-word}
th{background:#f2f2f2}
code{background:#f4f4f4;padding:0 3px;border-radius:3px;overflow-wrap:break-word}
pre{background:#f4f4f4;padding:0.6em;overflow-x:auto}
img{max-width:100%;height:auto;display:block;margin:0.4em 0}
h1{font-size:1.6em}h2{border-bottom:1px solid #ddd;padding-bottom:0.2em;margin-top:1.6em}
"""

_MIME = {".png": "image/png", ".jpg": "image/jpeg", ".jpeg": "image/jpeg",
         ".gif": "image/gif", ".svg": "image/svg+xml"}


def _image(alt: str, src: str, base: Path) -> str:
    if re.match(r"^[a-z][a-z0-9+.-]*:", src, re.I):
        return f"<em>[image not embedded: {html.escape(alt)}]</em>"
    path = (base / src).resolve()
    mime = _MIME.get(path.suffix.lower())
    if mime is None or not path.is_file():
        return f"<em>[missing image: {html.escape(src)}]</em>"
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return f'<img alt="{html.escape(alt)}" src="data:{mime};base64,{data}">'


def renderer(base: Path) -> MarkdownIt:
    """The CommonMark renderer with tables, embedded images and links as plain text."""
    md = MarkdownIt("commonmark", {"html": False}).enable("table")

    def image(self, tokens, idx, options, env):
        tok = tokens[idx]
        alt = "".join(c.content for c in (tok.children or []))
        return _image(alt, str(tok.attrs.get("src", "")), base)

    def link_open(self, tokens, idx, options, env):
        env.setdefault("links", []).append(str(tokens[idx].attrs.get("href", "")))
        return ""

    def link_close(self, tokens, idx, options, env):
        href = env["links"].pop()
        return f" ({html.escape(href)})" if href else ""

    md.add_render_rule("image", image)
    md.add_render_rule("link_open", link_open)
    md.add_render_rule("link_close", link_close)
    return md


def markdown_to_html(md: str, base: Path, title: str = "report") -> str:
    """Render ``md`` as a complete HTML page, embedding images found relative to ``base``.

    Parameters
    ----------
    md : str
        The markdown (CommonMark with tables).
    base : pathlib.Path
        Folder that image paths are relative to.
    title : str
        The page title.

    Returns
    -------
    str
        The HTML document.
    """
    body = renderer(Path(base)).render(md, {})
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            f"<title>{html.escape(title)}</title>\n<style>{CSS}</style>\n</head>\n<body>\n"
            + body + "</body>\n</html>\n")
