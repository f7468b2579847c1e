"""The static HTML page of tools.report: plain HTML and a little CSS, every text escaped, figures as data: URIs.

Figures are embedded (base64 data: URIs) so the page is one file that can be moved, mailed or
attached and still shows every figure; the cost is a third more bytes than the PNGs. Links to the
source tables (aggregate.csv, aggregate.md, the closed-loop CSVs, study.json) and to the trajectory
sheets are relative to the page, so they hold while the page stays beside the studies it was built from.
"""

from __future__ import annotations

import base64
import os
import re
from html import escape
from pathlib import Path

from tools.studies.report import Study, Table

MIME = {".png": "image/png", ".svg": "image/svg+xml", ".jpg": "image/jpeg", ".jpeg": "image/jpeg"}
NUMBER = re.compile(r"^-?(\d+\.?\d*|\.\d+)(e[-+]?\d+)?%?( \[.*\])?$")  # a value, or a mean with its interval
CODE = re.compile(r"`([^`]*)`")
CSS = """
body { font: 15px/1.45 system-ui, sans-serif; max-width: 74rem; margin: 2rem auto; padding: 0 1rem; color: #222; }
h2 { border-top: 2px solid #ccc; padding-top: 1rem; margin-top: 2.5rem; }
h2.toc { border: 0; margin-top: 1rem; font-size: 1.1em; }
.lede { font-weight: 600; }
.dir, .sources, .caption, .note { color: #555; font-size: 0.9em; }
.wide { overflow-x: auto; max-width: 100%; }
figcaption { font-size: 0.85em; color: #444; max-width: 60rem; }
.question { font-size: 1.1em; }
pre { background: #f4f4f4; padding: 0.6rem; overflow-x: auto; white-space: pre-wrap; word-break: break-all; }
table { border-collapse: collapse; margin: 0.5rem 0 1rem; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.2rem 0.5rem; text-align: left; vertical-align: top; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
tr:nth-child(even) td { background: #fafafa; }
.failed { color: #b00; }
figure { display: inline-block; margin: 0 1rem 1rem 0; max-width: 100%; vertical-align: top; }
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
    return (
        f'<div class="wide"><table><thead><tr>{head}</tr></thead><tbody>\n'
        + "\n".join(body)
        + "\n</tbody></table></div>"
    )


def rel(path: Path, page_dir: Path) -> str:
    """path as a link relative to the page."""
    return escape(Path(os.path.relpath(path, page_dir)).as_posix())


HEADINGS = (
    ("Rates", "Rates"),
    ("Paired", "Paired against the reference"),
    ("Seed-to-seed", "Seed-to-seed spread"),
    ("Means over seed", "Means over seeds"),
)  # aggregate.md's table captions start with these


def heading_of(caption: str) -> str:
    """A short heading for an aggregate.md table from the start of its caption."""
    return next((h for start, h in HEADINGS if caption.startswith(start)), caption.split(":")[0][:40])


def subsections(study: Study) -> list[tuple[str, str]]:
    """(anchor suffix, heading) of the parts of a study's section, in page order."""
    parts = [(f"table-{i}", heading_of(table.caption)) for i, table in enumerate(study.tables) if i]
    parts.append(("figures", "Figures"))
    parts += [("jobs", "Jobs"), ("reproduce", "Reproduce")]
    return parts


def trajectories_html(study: Study, page_dir: Path) -> str:
    """The trajectory sheets, one line per setting with a link per seed, or why there are none."""
    if not study.drive:
        return ""
    if not study.trajectories:
        return (
            '<p class="note">No trajectory sheets: no job folder holds tools.evaluate_drive\'s trajectories.png '
            "(the per-world drive logs and sheets were not kept with this study).</p>"
        )
    by: dict[str, list[dict]] = {}
    for sheet in study.trajectories:
        by.setdefault(sheet["setting"], []).append(sheet)
    items = "".join(
        f"<li>{escape(setting)}: "
        + ", ".join(
            f'<a href="{rel(study.path / s["file"], page_dir)}">seed {escape(s["seed"] or "-")}</a>'
            for s in sheets
        )
        + "</li>"
        for setting, sheets in by.items()
    )
    return (
        "<h4>Trajectory sheets</h4><p>The car's path on every world, coloured by speed, a sheet per setting "
        f"and seed (PNG, opens on its own):</p><ul>{items}</ul>"
    )


def study_html(study: Study, anchor: str, page_dir: Path) -> str:
    """One study's section: title and first line, question, tables, figures, jobs, command, source links."""
    parts = [f'<section id="{anchor}">', f"<h2>{escape(study.title or study.name)}</h2>"]
    if study.lede:
        parts.append(f'<p class="lede">{escape(study.lede)}</p>')
    parts += [
        f'<p class="question">{text(study.question)}</p>',
        f'<p class="dir">{escape(str(study.path))}</p>',
    ]
    parts += [f"<p>{text(note)}</p>" for note in study.notes]
    for number, table in enumerate(study.tables[1:], 1):
        parts.append(f'<h3 id="{anchor}-table-{number}">{text(subsections(study)[number - 1][1])}</h3>')
        parts.append(f'<p class="caption">{text(table.caption.rstrip(":"))}.</p>')
        parts.append(table_html(table))
    parts.append(f'<h3 id="{anchor}-figures">Figures</h3>')
    for figure, caption in study.figures:
        parts.append(
            f'<figure><img src="{data_uri(figure)}" alt="{escape(figure.name)}">'
            f"<figcaption><b>{escape(figure.name)}</b>: {escape(caption)}</figcaption></figure>"
        )
    parts.append(trajectories_html(study, page_dir))
    if study.tables:
        parts.append(f'<h3 id="{anchor}-jobs">Jobs</h3>')
        parts.append(table_html(study.tables[0]))
    parts.append(f'<h3 id="{anchor}-reproduce">Reproduce</h3><pre><code>{escape(study.command)}</code></pre>')
    links = [f'<a href="{rel(s, page_dir)}">{escape(s.name)}</a>' for s in study.sources]
    parts.append('<p class="sources">Source tables: ' + ", ".join(links) + "</p>")
    return "\n".join(parts) + "\n</section>"


def contents_html(studies: list[Study]) -> str:
    """The table of contents: a line per study with links to its parts."""
    items = []
    for i, study in enumerate(studies, 1):
        subs = " &middot; ".join(
            f'<a href="#study-{i}-{key}">{text(heading)}</a>' for key, heading in subsections(study)
        )
        items.append(
            f'<li><a href="#study-{i}">{escape(study.title or study.name)}</a><br><small>{subs}</small></li>'
        )
    return f'<nav><h2 class="toc">Contents</h2><ol>{"".join(items)}</ol></nav>'


def page(studies: list[Study], page_dir: Path, command: str) -> str:
    """The whole page: a title, a contents list, then one section per study."""
    sections = "\n".join(study_html(s, f"study-{i}", page_dir) for i, s in enumerate(studies, 1))
    return (
        '<!doctype html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n<title>Studies</title>\n'
        f"<style>{CSS}</style>\n</head>\n<body>\n<h1>Studies</h1>\n"
        f"<p>{len(studies)} {'study' if len(studies) == 1 else 'studies'}; page built by "
        f"<code>{escape(command)}</code> from each study's tables (tools.aggregate).</p>\n"
        f"{contents_html(studies)}\n{sections}\n</body>\n</html>\n"
    )
