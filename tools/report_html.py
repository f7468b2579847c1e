"""The static HTML page of tools.report: plain HTML and a little CSS, every text escaped, figures as data: URIs.

Figures are embedded (base64 data: URIs) so the page is one file that can be moved, mailed or
attached and still shows every figure; the cost is a third more bytes than the PNGs. Links to the
source tables (aggregate.csv, aggregate.md) are relative to the page, so they hold while the page
stays beside the studies it was built from.
"""

from __future__ import annotations

import base64
import os
import re
from html import escape
from pathlib import Path

from tools.report_study import SOURCES, Study, Table

MIME = {".png": "image/png", ".svg": "image/svg+xml", ".jpg": "image/jpeg", ".jpeg": "image/jpeg"}
NUMBER = re.compile(r"^-?(\d+\.?\d*|\.\d+)(e[-+]?\d+)?%?( \[.*\])?$")  # a value, or a mean with its interval
CODE = re.compile(r"`([^`]*)`")
CSS = """
body { font: 15px/1.45 system-ui, sans-serif; max-width: 78rem; margin: 2rem auto; padding: 0 1rem; color: #222; }
h2 { border-top: 2px solid #ccc; padding-top: 1rem; margin-top: 2.5rem; }
.dir, .sources { color: #666; font-size: 0.9em; }
.question { font-size: 1.1em; }
pre { background: #f4f4f4; padding: 0.6rem; overflow-x: auto; white-space: pre-wrap; word-break: break-all; }
table { border-collapse: collapse; margin: 0.5rem 0 1rem; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.2rem 0.5rem; text-align: left; vertical-align: top; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
tr:nth-child(even) td { background: #fafafa; }
.failed { color: #b00; }
figure { display: inline-block; margin: 0 1rem 1rem 0; }
img { max-width: 100%; border: 1px solid #ddd; }
"""


def text(value: str) -> str:
    """Escaped text with aggregate.md's `code` spans as <code>."""
    return CODE.sub(r"<code>\1</code>", escape(value))


def data_uri(path: Path) -> str:
    """The file as a base64 data: URI."""
    mime = MIME.get(path.suffix.lower(), "application/octet-stream")
    return f"data:{mime};base64,{base64.b64encode(path.read_bytes()).decode('ascii')}"


def table_html(table: Table) -> str:
    """A <table> of the parsed rows; numbers right-aligned, a failed job's status marked."""
    head = "".join(f"<th>{escape(cell)}</th>" for cell in table.header)
    body = []
    for row in table.rows:
        cells = []
        for cell in row:
            css = "num" if NUMBER.match(cell) else "failed" if cell.startswith("failed") else ""
            cells.append(f'<td class="{css}">{escape(cell)}</td>' if css else f"<td>{escape(cell)}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>\n" + "\n".join(body) + "\n</tbody></table>"


def study_html(study: Study, anchor: str, page_dir: Path) -> str:
    """One study's section: heading, question, sweep, command, tables, figures, source links."""
    parts = [f'<section id="{anchor}">', f"<h2>{escape(study.name)}</h2>",
             f'<p class="dir">{escape(str(study.path))}</p>', f'<p class="question">{escape(study.question)}</p>']
    if study.sweep:
        parts.append("<h3>Sweep</h3><ul>" + "".join(f"<li><code>{escape(k)}</code>: {escape(', '.join(v))}</li>"
                                                    for k, v in study.sweep.items()) + "</ul>")
    parts.append(f"<h3>Reproduce</h3><pre><code>{escape(study.command)}</code></pre>")
    parts += [f"<p>{text(note)}</p>" for note in study.notes]
    for number, table in enumerate(study.tables):
        parts.append("<h3>Jobs</h3>" if number == 0 else f"<h3>{text(table.caption.rstrip(':'))}</h3>")
        parts.append(table_html(table))
    if study.figures:
        parts.append("<h3>Figures</h3>")
        parts += [f'<figure><img src="{data_uri(f)}" alt="{escape(f.name)}"><figcaption>{escape(f.name)}'
                  "</figcaption></figure>" for f in study.figures]
    links = [f'<a href="{escape(Path(os.path.relpath(study.path / s, page_dir)).as_posix())}">{s}</a>'
             for s in SOURCES if (study.path / s).is_file()]
    parts.append('<p class="sources">Source tables: ' + ", ".join(links) + "</p>")
    return "\n".join(parts) + "\n</section>"


def page(studies: list[Study], page_dir: Path, command: str) -> str:
    """The whole page: a title, a contents list, then one section per study."""
    contents = "".join(f'<li><a href="#study-{i}">{escape(s.name)}</a> ({escape(s.path.name)})</li>'
                       for i, s in enumerate(studies, 1))
    sections = "\n".join(study_html(s, f"study-{i}", page_dir) for i, s in enumerate(studies, 1))
    return ("<!doctype html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>Studies</title>\n"
            f"<style>{CSS}</style>\n</head>\n<body>\n<h1>Studies</h1>\n"
            f"<p>{len(studies)} {'study' if len(studies) == 1 else 'studies'}; page built by "
            f"<code>{escape(command)}</code>.</p>\n<ul>{contents}</ul>\n{sections}\n</body>\n</html>\n")
