"""A small Markdown -> HTML converter for the FMUs' documentation/index.html (no dependencies).

Covers what the component READMEs use: ATX headings, paragraphs, bullet and
numbered lists, pipe tables, fenced and indented code blocks, inline code,
bold, italics and links.  Everything else is passed through as escaped text.
"""
from __future__ import annotations

import html
import re

_INLINE = [
    (re.compile(r"\*\*(.+?)\*\*"), r"<strong>\1</strong>"),
    (re.compile(r"(?<![\w*])\*(?!\s)(.+?)(?<!\s)\*(?![\w*])"), r"<em>\1</em>"),
    (re.compile(r"\[([^\]]+)\]\(([^)\s]+)\)"), r'<a href="\2">\1</a>'),
]


def inline(text: str) -> str:
    """Escape, then mark up; code spans are kept literal."""
    parts = re.split(r"(`[^`]+`)", text)
    out = []
    for part in parts:
        if len(part) > 1 and part.startswith("`") and part.endswith("`"):
            out.append(f"<code>{html.escape(part[1:-1])}</code>")
            continue
        s = html.escape(part, quote=False)
        for pat, rep in _INLINE:
            s = pat.sub(rep, s)
        out.append(s)
    return "".join(out)


def _table(rows: list[str]) -> str:
    cells = [[c.strip() for c in r.strip().strip("|").split("|")] for r in rows]
    head, body = cells[0], [r for r in cells[2:]]
    th = "".join(f"<th>{inline(c)}</th>" for c in head)
    trs = "".join("<tr>" + "".join(f"<td>{inline(c)}</td>" for c in r) + "</tr>\n" for r in body)
    return f"<table>\n<tr>{th}</tr>\n{trs}</table>"


_LIST = re.compile(r"^\s*(?:[-*+]|\d+[.)])\s+")


def _block(lines: list[str], i: int) -> tuple[str, int]:
    """One block starting at lines[i] -> (html, next index)."""
    line = lines[i]
    if line.startswith("```"):
        j = i + 1
        while j < len(lines) and not lines[j].startswith("```"):
            j += 1
        return f"<pre><code>{html.escape(chr(10).join(lines[i + 1:j]))}</code></pre>", j + 1
    if line.startswith("    ") or line.startswith("\t"):
        j = i
        while j < len(lines) and (lines[j].startswith("    ") or lines[j].startswith("\t") or not lines[j].strip()):
            j += 1
        code = "\n".join(l[4:] if l.startswith("    ") else l.lstrip("\t") for l in lines[i:j]).rstrip()
        return f"<pre><code>{html.escape(code)}</code></pre>", j
    m = re.match(r"^(#{1,6})\s+(.*?)\s*#*\s*$", line)
    if m:
        n = len(m.group(1))
        return f"<h{n}>{inline(m.group(2))}</h{n}>", i + 1
    if line.lstrip().startswith("|") and i + 1 < len(lines) and re.match(r"^\s*\|?[\s:|-]+\|?\s*$", lines[i + 1]):
        j = i
        while j < len(lines) and lines[j].lstrip().startswith("|"):
            j += 1
        return _table(lines[i:j]), j
    if _LIST.match(line):
        tag = "ol" if re.match(r"^\s*\d", line) else "ul"
        items, j = [], i
        while j < len(lines) and lines[j].strip():
            if _LIST.match(lines[j]):
                items.append(_LIST.sub("", lines[j]))
            else:
                items[-1] += " " + lines[j].strip()
            j += 1
        return f"<{tag}>" + "".join(f"<li>{inline(t)}</li>" for t in items) + f"</{tag}>", j
    j = i
    while j < len(lines) and lines[j].strip() and not lines[j].startswith(("#", "```", "    ")) \
            and not (j > i and _LIST.match(lines[j])):
        j += 1
    return f"<p>{inline(' '.join(l.strip() for l in lines[i:j]))}</p>", max(j, i + 1)


def to_html(markdown: str) -> str:
    lines = markdown.splitlines()
    out, i = [], 0
    while i < len(lines):
        if not lines[i].strip():
            i += 1
            continue
        block, i = _block(lines, i)
        out.append(block)
    return "\n".join(out)


def page(title: str, body: str) -> str:
    style = ("body{font-family:sans-serif;max-width:60em;margin:2em auto;line-height:1.4}"
             "table{border-collapse:collapse}td,th{border:1px solid #aaa;padding:2px 6px;text-align:left}"
             "pre{background:#f4f4f4;padding:6px;overflow-x:auto}code{background:#f4f4f4}")
    return (f'<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n<title>{html.escape(title)}</title>\n'
            f"<style>{style}</style>\n</head>\n<body>\n{body}\n</body>\n</html>\n")
