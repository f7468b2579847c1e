"""tools.report: two tiny real studies on one page, its tables exactly aggregate.md's rows, every figure embedded with
its caption, sections that say what they hold, unfinished jobs named, the page checked in headless Chromium (figures
drawn, local links resolving, no horizontal overflow at 1280 px), the reproduce command rerunning the study into its
dir; bad input (an unknown reference setting among it) one line, exit 2."""

from __future__ import annotations

import base64
import csv
import json
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
from html import unescape
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlparse

import pytest
from programs import run_tool
from test_study import PURSUIT, ROOT, TINY, job_logs, study

pytestmark = pytest.mark.slow

NAME = 'tiny <model> & "lstm"'  # the page must escape it
CHECK = (
    '<script>addEventListener("load", () => document.body.setAttribute("data-check", JSON.stringify({'
    "images: [...document.images].map(i => [i.alt, i.complete, i.naturalWidth]), "
    'links: [...document.links].map(a => a.href), ids: [...document.querySelectorAll("[id]")].map(e => e.id), '
    "width: document.documentElement.scrollWidth, view: window.innerWidth})));</script>"
)


class Page(HTMLParser):
    """The parts of the page the tests look at: h2 texts, tables as rows of cell text, img srcs, links, <pre> text."""

    def __init__(self, html: str) -> None:
        super().__init__()
        self.h2, self.tables, self.images, self.links, self.pre = [], [], [], [], []
        self._text, self._tag = None, None
        self.feed(html)

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "table":
            self.tables.append([])
        elif tag == "tr":
            self.tables[-1].append([])
        elif tag == "img":
            self.images.append(attrs["src"])
        elif tag == "a":
            self.links.append(attrs["href"])
        if tag in ("h2", "td", "th", "pre"):
            self._text, self._tag = [], tag

    def handle_data(self, data):
        if self._text is not None:
            self._text.append(data)

    def handle_endtag(self, tag):
        if tag != self._tag:
            return
        text = "".join(self._text)
        if tag in ("td", "th"):
            self.tables[-1][-1].append(text)
        else:
            (self.h2 if tag == "h2" else self.pre).append(text)
        self._text = self._tag = None


@pytest.fixture(scope="module")
def studies(tmp_path_factory) -> tuple[Path, Path, Path]:
    """A model study (+experiment=model, two models, with per_step.png) and a drive study with a failing job."""
    tmp = tmp_path_factory.mktemp("report")
    store, model, drive = tmp / "store", tmp / "model", tmp / "drive"
    made = study(
        tmp,
        "-m",
        "+experiment=model",
        *TINY,
        "ood.episodes=0",
        f"name='{NAME}'",
        f"store={store}",
        f"hydra.sweep.dir={model}",
        "hydra/launcher=joblib",
    )
    assert made.returncode == 0, made.stderr[-3000:]
    made = study(
        tmp,
        "-m",
        *PURSUIT,
        "drive.worlds=2,0",
        "planner.throttle=0.3,0.6",
        f"store={store}",
        f"hydra.sweep.dir={drive}",
        "hydra/launcher=joblib",
    )
    assert made.returncode == 1, made.stderr[-3000:]  # the drive.worlds=0 jobs fail, as they should
    for name in ("aggregate.csv", "aggregate.md"):
        (drive / name).unlink()  # the report aggregates a dir without its table
    return tmp, model, drive


@pytest.fixture(scope="module")
def page(studies) -> tuple[Path, str]:
    tmp, model, drive = studies
    out = tmp / "site" / "report.html"
    made = report(
        f"dirs=[{model},{drive}]", f"out={out}", "reference='planner.throttle=0.3'", hydra=tmp / "hydra"
    )
    assert made.returncode == 0, made.stderr
    return out, out.read_text()


def report(
    *overrides: str, hydra: Path, cwd: Path = ROOT, fresh: bool = False
) -> subprocess.CompletedProcess:
    """`python -m tools.report` with these overrides, its Hydra output dir `hydra`: inside this process, or with
    `fresh` in a process of its own."""
    if not fresh:
        return run_tool("tools.report", *overrides, f"hydra.run.dir={hydra}", cwd=cwd)
    return subprocess.run(
        [sys.executable, "-m", "tools.report", *overrides, f"hydra.run.dir={hydra}"],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=300,
    )


def md_rows(path: Path) -> list[str]:
    """aggregate.md's table rows, without the |---| lines."""
    return [
        line for line in path.read_text().splitlines() if line.startswith("|") and not line.startswith("|---")
    ]


def test_the_page_has_every_study_table_and_figure_escaped_and_linked(studies, page):
    _, model, drive = studies
    out, html = page
    parsed = Page(html)
    assert parsed.h2[0] == "Contents" and len(parsed.h2) == 3
    assert parsed.h2[1].startswith(NAME + ": model = transformer, lstm")
    assert parsed.h2[2] == (
        "custom on default worlds: drive.worlds = 2, 0; planner.throttle = 0.3, 0.6; 2 worlds x 1 seed"
    )  # what the section holds
    assert "<model>" not in html and "tiny &lt;model&gt; &amp; &quot;lstm&quot;" in html
    assert "Does the transformer beat the LSTM, and at which horizon?" in html  # the experiment's question
    assert (
        "Fixed: stages=[evaluate_drive], planner=pursuit" in html
        and "4 runs: 2 settings x 2 worlds x 1 seed." in html
    )
    assert "2 of 4 jobs did not finish" in html and html.count("drive.worlds must be at least 1, got 0") >= 2
    assert (drive / "aggregate.csv").is_file() and (drive / "aggregate.md").is_file()  # aggregated again

    rows = [row for table in parsed.tables for row in table]
    expected = md_rows(model / "aggregate.md") + md_rows(drive / "aggregate.md")
    assert len(parsed.tables) == 2 + 4 and len(rows) == len(
        expected
    )  # model: jobs, means; drive: + rates, pairs, seeds
    assert sorted("| " + " | ".join(c.replace("|", "\\|") for c in row) + " |" for row in rows) == sorted(
        expected
    )
    assert any(row[:3] == ["0", "transformer", "ok"] for row in rows)
    assert any("failed: drive.worlds must be at least 1, got 0" in cell for row in rows for cell in row)
    paired = next(row for row in rows if row[:2] == ["planner.throttle=0.6", "planner.throttle=0.3"])
    assert paired[2] == "2"  # the two worlds both settings drove, paired

    figures = []
    for folder in (model, drive):
        info = json.loads((folder / "study.json").read_text())
        figures += [(folder / f["file"], f["caption"]) for f in info["figures"]]
    names = [f.name for f, _ in figures]
    assert names[:1] == ["per_step.png"] and {"rates.png", "hits.png", "outcomes.png", "paired.png"} <= set(
        names
    )
    assert len(parsed.images) == len(figures)
    for src, (figure, caption) in zip(parsed.images, figures):
        kind, _, data = src.partition(",")
        assert kind == "data:image/png;base64" and base64.b64decode(data) == figure.read_bytes()
        assert len(caption) > 40 and caption in html.replace("&#x27;", "'")
    links = [out.parent / href for href in parsed.links if not href.startswith("#")]
    assert all(link.resolve().is_file() for link in links)
    assert {link.name for link in links} >= {
        "aggregate.csv",
        "aggregate.md",
        "study.json",
        "runs.csv",
        "paired.csv",
        "settings.csv",
        "seeds.csv",
        "trajectories.png",
    }
    assert sum(link.name == "trajectories.png" for link in links) == 2  # a sheet per setting (one seed)


def test_aggregate_writes_the_numbers_the_page_shows(studies, page):
    _, _, drive = studies
    with open(drive / "paired.csv", newline="") as handle:
        (row,) = list(csv.DictReader(handle))
    assert (row["setting"], row["reference"], row["pairs"]) == (
        "planner.throttle=0.6",
        "planner.throttle=0.3",
        "2",
    )
    md = (drive / "aggregate.md").read_text()
    assert f"| {row['goal_only_setting']} / {row['goal_only_reference']} |" in md
    with open(drive / "settings.csv", newline="") as handle:
        settings = list(csv.DictReader(handle))
    assert [(s["setting"], s["runs"]) for s in settings] == [
        ("planner.throttle=0.3", "2"),
        ("planner.throttle=0.6", "2"),
    ]
    for s in settings:
        assert f"| {s['setting']} | 2 | {float(s['goal_rate']):.2f} [{float(s['goal_low']):.2f}, " in md


def test_the_reproduce_command_reruns_the_study_into_its_dir_reusing_every_stage(studies, page):
    tmp, model, _ = studies
    command = shlex.split(Page(page[1]).pre[0])
    assert (
        command[:4] == ["python", "-m", "tools.study", "--multirun"] and f"hydra.sweep.dir={model}" in command
    )
    before = {n: json.loads((model / n / "metrics.json").read_text())["scalars"] for n in job_logs(model)}
    again = study(tmp, *command[3:])
    assert again.returncode == 0, again.stderr[-3000:]
    for name, text in job_logs(model).items():
        assert "train: reusing" in text and "evaluate_model: reusing" in text
        assert json.loads((model / name / "metrics.json").read_text())["scalars"] == before[name]


def scratch_env(folder: Path) -> dict[str, str]:
    """The environment with home, config, cache and temporary files in folder: Chromium writes to all four."""
    return {
        **os.environ,
        "TMPDIR": str(folder),
        "HOME": str(folder),
        "XDG_CONFIG_HOME": str(folder / "config"),
        "XDG_CACHE_HOME": str(folder / "cache"),
    }


@pytest.mark.skipif(
    shutil.which("chromium") is None, reason="no chromium binary on PATH (apt-get install chromium)"
)
def test_headless_chromium_draws_every_figure_resolves_every_link_and_fits_1280_px(page, tmp_path):
    out, html = page
    check = out.parent / "check.html"  # beside the page, so it resolves everything as the page does
    check.write_text(html.replace("</body>", CHECK + "</body>"))
    # Chromium's SingletonSocket goes in TMPDIR, and a unix socket's path holds at most 107 bytes: tmp_path,
    # under pytest-xdist one folder deeper, can be too long for it, so its temporary files go in a short folder
    short = tempfile.TemporaryDirectory(prefix="chromium_")
    try:
        result = subprocess.run(
            [
                "chromium",
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--window-size=1280,900",
                f"--user-data-dir={tmp_path / 'profile'}",
                "--dump-dom",
                check.as_uri(),
            ],
            capture_output=True,
            text=True,
            timeout=120,
            env={**scratch_env(tmp_path), "TMPDIR": short.name},
        )
    finally:
        check.unlink()
        short.cleanup()
    assert result.returncode == 0, result.stderr[-2000:]
    marker = 'data-check="'
    found = json.loads(unescape(result.stdout.split(marker, 1)[1].split('"', 1)[0]))
    assert len(found["images"]) == len(Page(html).images) > 0
    assert all(complete and width > 0 for _, complete, width in found["images"]), found["images"]
    local = [urlparse(href) for href in found["links"] if href.startswith("file:")]
    assert len(local) == len(found["links"]) > 10  # every link is local: the page reads offline
    for link in local:
        if link.path == check.as_uri().removeprefix("file://"):
            assert link.fragment in found["ids"], link  # a contents link to a part of this page
        else:
            assert Path(unquote(link.path)).is_file(), link
    assert found["view"] == 1280 and found["width"] <= found["view"], found  # no horizontal overflow


def test_bad_input_is_one_line_exit_2(studies, tmp_path, tmp_path_factory):
    _, model, _ = studies
    cases = [
        ([f"dirs=[{tmp_path / 'nope'}]"], f"dirs: {tmp_path / 'nope'} does not exist or is not a directory"),
        ([f"dirs={model / '0'}"], f"dirs: {model / '0'} is not a multirun dir (no multirun.yaml in it)"),
        ([f"dirs=[{model}]", f"out={tmp_path}"], f"out={tmp_path} is a directory; give the page's file name"),
        (
            [],
            "no studies: no dirs given and no multirun/study/<name>/<time>/multirun.yaml; run tools.study first",
        ),
    ]
    broken = tmp_path / "broken"
    (broken / "0" / ".hydra").mkdir(parents=True)
    (broken / "0" / ".hydra" / "overrides.yaml").write_text("[]\n")
    (broken / "multirun.yaml").write_text("hydra: {job: {name: study}}\n")
    cases.append(
        (
            [f"dirs=[{broken}]"],
            f"dirs: {broken}: its multirun.yaml is not Hydra's multirun config (no runtime, overrides section)",
        )
    )
    _, _, drive = studies
    cases.append(
        (
            [f"dirs=[{drive}]", "reference=sampling", f"out={tmp_path / 'r.html'}"],
            f"dirs: {drive}: reference setting sampling (given) is not in the study; it holds "
            "planner.throttle=0.3, planner.throttle=0.6",
        )
    )
    hydra = tmp_path_factory.mktemp(
        "hydra"
    )  # outside the folder the run starts in, which must stay as it was
    for overrides, message in cases:
        # the case without dirs through a real `python -m`, the others inside this process
        refused = report(*overrides, hydra=hydra, cwd=tmp_path, fresh=not overrides)
        assert refused.returncode == 2
        assert refused.stderr.splitlines() == [f"tools.report: error: {message}"]
    assert (
        sorted(p.name for p in tmp_path.iterdir()) == ["broken"] and not (broken / "aggregate.csv").exists()
    )
    assert (drive / "paired.csv").is_file()  # the refused reference left the tables as they were


def test_the_module_runs_as_a_command(studies, tmp_path):
    _, model, _ = studies
    result = report(f"dirs=[{model}]", f"out={tmp_path / 'r.html'}", hydra=tmp_path / "hydra", fresh=True)
    assert result.returncode == 0 and result.stdout.strip() == f"1 study: {tmp_path / 'r.html'}", (
        result.stderr
    )
