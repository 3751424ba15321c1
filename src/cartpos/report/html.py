"""Turn the report's markdown into one self-contained HTML file.

A small converter for the markdown subset the report (and its hook sections) use: ``#``
headings, paragraphs, pipe tables, ``-`` and ``1.`` lists, fenced code, images on a line of
their own, and inline ``code``, ``**bold**`` and ``*italic*``. Images are read from disk and
embedded as base64 ``data:`` URIs; links become plain text, so the page makes no request of
any kind: no external CSS, scripts, fonts or images.
"""

from __future__ import annotations

import base64
import html
import re
from pathlib import Path

CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;max-width:1100px;
margin:2em auto;padding:0 1em;line-height:1.45;color:#222}
table{border-collapse:collapse;margin:0.8em 0;font-size:0.88em}
th,td{border:1px solid #ccc;padding:3px 6px;vertical-align:top}
th{background:#f2f2f2}
code{background:#f4f4f4;padding:0 3px;border-radius:3px}
pre{background:#f4f4f4;padding:0.6em;overflow-x:auto}
img{max-width:100%;height:auto;display:block;margin:0.4em 0}
h1{font-size:1.6em}h2{border-bottom:1px solid #ddd;padding-bottom:0.2em;margin-top:1.6em}
"""

_IMG = re.compile(r"^!\[(?P<alt>[^\]]*)\]\((?P<src>[^)\s]+)\)\s*$")
_LINK = re.compile(r"(?<!!)\[([^\]]+)\]\(([^)\s]+)\)")
_CODE = re.compile(r"`([^`]+)`")
_BOLD = re.compile(r"\*\*(.+?)\*\*")
_EM = re.compile(r"(?<![\*\w])\*(?!\s)(.+?)(?<!\s)\*(?![\*\w])")
_MIME = {".png": "image/png", ".jpg": "image/jpeg", ".jpeg": "image/jpeg",
         ".gif": "image/gif", ".svg": "image/svg+xml"}


def inline(text: str) -> str:
    """Convert inline markdown (code, bold, italic, links as text) to escaped HTML.

    Code spans are set aside first, so bold or italic may enclose them.
    """
    codes: list[str] = []

    def keep(m: re.Match) -> str:
        codes.append(f"<code>{html.escape(m.group(1))}</code>")
        return f"\x00{len(codes) - 1}\x00"

    s = html.escape(_CODE.sub(keep, text), quote=False)
    s = _LINK.sub(lambda m: f"{m.group(1)} ({m.group(2)})", s)
    s = _BOLD.sub(r"<strong>\1</strong>", s)
    s = _EM.sub(r"<em>\1</em>", s)
    return re.sub("\x00(\\d+)\x00", lambda m: codes[int(m.group(1))], s)


def _split_row(line: str) -> list[str]:
    s = line.strip()
    if s.startswith("|"):
        s = s[1:]
    if s.endswith("|") and not s.endswith("\\|"):
        s = s[:-1]
    cells = re.split(r"(?<!\\)\|", s)
    return [c.strip().replace("\\|", "|") for c in cells]


def _image(alt: str, src: str, base: Path) -> str:
    if re.match(r"^[a-z][a-z0-9+.-]*:", src, re.I):
        return f"<p><em>[image not embedded: {html.escape(alt)}]</em></p>"
    path = (base / src).resolve()
    mime = _MIME.get(path.suffix.lower())
    if mime is None or not path.is_file():
        return f"<p><em>[missing image: {html.escape(src)}]</em></p>"
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return (f'<img alt="{html.escape(alt)}" src="data:{mime};base64,{data}">')


def markdown_to_html(md: str, base: Path, title: str = "report") -> str:
    """Convert ``md`` to a complete HTML page, embedding images found relative to ``base``.

    Parameters
    ----------
    md : str
        The markdown.
    base : pathlib.Path
        Folder that image paths are relative to.
    title : str
        The page title.

    Returns
    -------
    str
        The HTML document.
    """
    lines = md.splitlines()
    body: list[str] = []
    para: list[str] = []
    i = 0

    def flush() -> None:
        if para:
            body.append("<p>" + inline(" ".join(para)) + "</p>")
            para.clear()

    while i < len(lines):
        line = lines[i]
        stripped = line.strip()
        if not stripped:
            flush()
            i += 1
            continue
        if stripped.startswith("```"):
            flush()
            j = i + 1
            code = []
            while j < len(lines) and not lines[j].strip().startswith("```"):
                code.append(lines[j])
                j += 1
            body.append("<pre><code>" + html.escape("\n".join(code)) + "</code></pre>")
            i = j + 1
            continue
        m = re.match(r"^(#{1,6})\s+(.*)$", stripped)
        if m:
            flush()
            n = len(m.group(1))
            body.append(f"<h{n}>{inline(m.group(2))}</h{n}>")
            i += 1
            continue
        m = _IMG.match(stripped)
        if m:
            flush()
            body.append(_image(m.group("alt"), m.group("src"), base))
            i += 1
            continue
        if (stripped.startswith("|") and i + 1 < len(lines)
                and re.match(r"^\|?\s*:?-{2,}", lines[i + 1].strip())):
            flush()
            head = _split_row(stripped)
            j = i + 2
            rows = []
            while j < len(lines) and lines[j].strip().startswith("|"):
                rows.append(_split_row(lines[j]))
                j += 1
            t = ["<table><thead><tr>" + "".join(f"<th>{inline(h)}</th>" for h in head)
                 + "</tr></thead><tbody>"]
            for r in rows:
                t.append("<tr>" + "".join(f"<td>{inline(c)}</td>" for c in r) + "</tr>")
            t.append("</tbody></table>")
            body.append("".join(t))
            i = j
            continue
        m = re.match(r"^(-|\*|\d+\.)\s+(.*)$", stripped)
        if m:
            flush()
            tag = "ol" if m.group(1)[0].isdigit() else "ul"
            items = []
            j = i
            while j < len(lines):
                mm = re.match(r"^(-|\*|\d+\.)\s+(.*)$", lines[j].strip())
                if mm:
                    items.append(mm.group(2))
                elif lines[j].strip() and items and lines[j].startswith((" ", "\t")):
                    items[-1] += " " + lines[j].strip()
                else:
                    break
                j += 1
            body.append(f"<{tag}>" + "".join(f"<li>{inline(it)}</li>" for it in items)
                        + f"</{tag}>")
            i = j
            continue
        para.append(stripped)
        i += 1
    flush()
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            f"<title>{html.escape(title)}</title>\n<style>{CSS}</style>\n</head>\n<body>\n"
            + "\n".join(body) + "\n</body>\n</html>\n")
