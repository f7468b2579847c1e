"""tools.report: two tiny real studies on one page, its tables exactly aggregate.md's rows, every figure embedded and
drawn by headless Chromium, the reproduce command rerunning the study into its dir; bad input one line, exit 2."""

from __future__ import annotations

import base64
import json
import os
import shlex
import shutil
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path

import pytest
from test_study import PURSUIT, ROOT, TINY, job_logs, study

from tools.report import main

NAME = 'tiny <model> & "lstm"'  # the page must escape it
CHECK = ('<script>addEventListener("load", () => document.body.setAttribute("data-images", JSON.stringify('
         '[...document.images].map(i => [i.alt, i.complete, i.naturalWidth]))));</script>')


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
    made = study(tmp, "-m", "+experiment=model", *TINY, "ood.episodes=0", f"name='{NAME}'", f"store={store}",
                 f"hydra.sweep.dir={model}", "hydra/launcher=joblib")
    assert made.returncode == 0, made.stderr[-3000:]
    made = study(tmp, "-m", *PURSUIT, "drive.worlds=1,0", f"store={store}", f"hydra.sweep.dir={drive}",
                 "hydra/launcher=joblib")
    assert made.returncode == 1, made.stderr[-3000:]  # job 1 fails, as it should
    for name in ("aggregate.csv", "aggregate.md"):
        (drive / name).unlink()  # the report aggregates a dir without its table
    return tmp, model, drive


@pytest.fixture(scope="module")
def page(studies) -> tuple[Path, str]:
    tmp, model, drive = studies
    out = tmp / "site" / "report.html"
    main([str(model), str(drive), "--out", str(out)])
    return out, out.read_text()


def md_rows(path: Path) -> list[str]:
    """aggregate.md's table rows, without the |---| lines."""
    return [line for line in path.read_text().splitlines() if line.startswith("|") and not line.startswith("|---")]


def test_the_page_has_every_study_table_and_figure_escaped_and_linked(studies, page):
    _, model, drive = studies
    out, html = page
    parsed = Page(html)
    assert parsed.h2 == [NAME, "custom"]
    assert "<model>" not in html and "tiny &lt;model&gt; &amp; &quot;lstm&quot;" in html
    assert "Does the transformer beat the LSTM, and at which horizon?" in html  # the experiment's question
    assert (drive / "aggregate.csv").is_file() and (drive / "aggregate.md").is_file()  # aggregated again

    rows = [row for table in parsed.tables for row in table]
    expected = md_rows(model / "aggregate.md") + md_rows(drive / "aggregate.md")
    assert len(parsed.tables) == 4 and len(rows) == len(expected)  # per study: the jobs and the grouped means
    assert ["| " + " | ".join(c.replace("|", "\\|") for c in row) + " |" for row in rows] == expected
    assert any(row[:3] == ["0", "transformer", "ok"] for row in rows)
    assert any("failed: drive.worlds must be at least 1, got 0" in cell for row in rows for cell in row)

    figures = sorted(model.glob("*.png")) + sorted(drive.glob("*.png"))
    assert [f.name for f in figures][:1] == ["per_step.png"] and len(parsed.images) == len(figures)
    for src, figure in zip(parsed.images, figures):
        kind, _, data = src.partition(",")
        assert kind == "data:image/png;base64" and base64.b64decode(data) == figure.read_bytes()
    links = [out.parent / href for href in parsed.links if not href.startswith("#")]
    assert len(links) == 4 and all(link.resolve().is_file() for link in links)  # each study's csv and md


def test_the_reproduce_command_reruns_the_study_into_its_dir_reusing_every_stage(studies, page):
    tmp, model, _ = studies
    command = shlex.split(Page(page[1]).pre[0])
    assert command[:4] == ["python", "-m", "tools.study", "--multirun"] and f"hydra.sweep.dir={model}" in command
    before = {n: json.loads((model / n / "metrics.json").read_text())["scalars"] for n in job_logs(model)}
    again = study(tmp, *command[3:])
    assert again.returncode == 0, again.stderr[-3000:]
    for name, text in job_logs(model).items():
        assert "train: reusing" in text and "evaluate_model: reusing" in text
        assert json.loads((model / name / "metrics.json").read_text())["scalars"] == before[name]


def scratch_env(folder: Path) -> dict[str, str]:
    """The environment with home, config, cache and temporary files in folder: Chromium writes to all four."""
    return {**os.environ, "TMPDIR": str(folder), "HOME": str(folder), "XDG_CONFIG_HOME": str(folder / "config"),
            "XDG_CACHE_HOME": str(folder / "cache")}


@pytest.mark.skipif(shutil.which("chromium") is None, reason="no chromium binary on PATH (apt-get install chromium)")
def test_headless_chromium_draws_every_figure(page, tmp_path):
    out, html = page
    check = out.parent / "check.html"  # beside the page, so it resolves everything as the page does
    check.write_text(html.replace("</body>", CHECK + "</body>"))
    try:
        result = subprocess.run(["chromium", "--headless", "--no-sandbox", "--disable-gpu",
                                 f"--user-data-dir={tmp_path / 'profile'}", "--dump-dom", check.as_uri()],
                                capture_output=True, text=True, timeout=120, env=scratch_env(tmp_path))
    finally:
        check.unlink()
    assert result.returncode == 0, result.stderr[-2000:]
    marker = 'data-images="'
    images = json.loads(result.stdout.split(marker, 1)[1].split('"', 1)[0].replace("&quot;", '"'))
    assert len(images) == len(Page(html).images) > 0
    assert all(complete and width > 0 for _, complete, width in images), images


def test_bad_input_is_one_line_exit_2(studies, tmp_path, monkeypatch, capsys):
    _, model, _ = studies
    cases = [([str(tmp_path / "nope")], f"DIR={tmp_path / 'nope'} does not exist or is not a directory"),
             ([str(model / "0")], f"DIR={model / '0'} is not a multirun dir (no multirun.yaml in it)"),
             ([str(model), "--out", str(tmp_path)], f"--out={tmp_path} is a directory; give the page's file name"),
             ([], "no studies: no DIR given and no multirun/study/<name>/<time>/multirun.yaml; run tools.study first")]
    broken = tmp_path / "broken"
    (broken / "0" / ".hydra").mkdir(parents=True)
    (broken / "0" / ".hydra" / "overrides.yaml").write_text("[]\n")
    (broken / "multirun.yaml").write_text("hydra: {job: {name: study}}\n")
    cases.append(([str(broken)], f"DIR={broken}: its multirun.yaml is not Hydra's multirun config "
                                 "(no runtime, overrides section)"))
    monkeypatch.chdir(tmp_path)
    for argv, message in cases:
        with pytest.raises(SystemExit) as exit_info:
            main(argv)
        assert exit_info.value.code == 2
        assert capsys.readouterr().err.splitlines() == [f"tools.report: error: {message}"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["broken"] and not (broken / "aggregate.csv").exists()


def test_the_module_runs_as_a_command(studies, tmp_path):
    _, model, _ = studies
    result = subprocess.run([sys.executable, "-m", "tools.report", str(model), "--out", str(tmp_path / "r.html")],
                            cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0 and result.stdout.strip() == f"1 study: {tmp_path / 'r.html'}", result.stderr
