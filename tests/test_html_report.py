"""The HTML report (`apf report`), tested in a real headless Chromium driven through the Chrome DevTools
protocol over a pipe (``--remote-debugging-pipe``: JSON messages separated by NUL bytes on file
descriptors 3 and 4), so that no browser-automation package and no browser download is needed."""

from __future__ import annotations

import base64
import contextlib
import io
import json
import os
import re
import select
import shutil
import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from apfcli import __version__
from apfcli.cli import app
from apfcli.html_report import ResultsError, read_results, write_report

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-dev-shm-usage",
    "--hide-scrollbars",
    "--window-size=1280,900",
)


def chromium_path() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        found = shutil.which(name)
        if found:
            return found
    return None


class Browser:
    """A headless Chromium and one page in it, driven by DevTools commands over a pipe."""

    def __init__(self, executable: str, profile: Path):
        to_browser_read, self._to_browser = os.pipe()
        self._from_browser, from_browser_write = os.pipe()
        # The browser reads commands on fd 3 and writes replies and events on fd 4. The child moves the
        # pipe ends there before exec; keeping 3 and 4 open through close_fds needs them in pass_fds.
        self.log = (profile / "chromium.log").open("wb")
        self.process = subprocess.Popen(
            [
                executable,
                *CHROMIUM_FLAGS,
                f"--user-data-dir={profile}",
                "--remote-debugging-pipe",
                "about:blank",
            ],
            stdin=subprocess.DEVNULL,
            stdout=self.log,
            stderr=self.log,
            pass_fds=(3, 4),
            preexec_fn=lambda: (os.dup2(to_browser_read, 3), os.dup2(from_browser_write, 4)),
        )
        os.close(to_browser_read)
        os.close(from_browser_write)
        self._buffer = b""
        self._next_id = 0
        self.events: list[dict[str, Any]] = []
        target = self.send("Target.createTarget", {"url": "about:blank"})["targetId"]
        self.session = self.send("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
        for domain in ("Page", "Runtime", "Log"):
            self.send(f"{domain}.enable", session=True)
        self.send(
            "Emulation.setDeviceMetricsOverride",
            {"width": 1280, "height": 900, "deviceScaleFactor": 1, "mobile": False},
            session=True,
        )

    def _read_message(self, deadline: float) -> dict[str, Any]:
        while b"\0" not in self._buffer:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise TimeoutError("no answer from the browser")
            ready, _, _ = select.select([self._from_browser], [], [], remaining)
            if ready:
                chunk = os.read(self._from_browser, 1 << 20)
                if not chunk:
                    raise RuntimeError("the browser closed its pipe")
                self._buffer += chunk
        message, self._buffer = self._buffer.split(b"\0", 1)
        return json.loads(message)

    def send(
        self, method: str, params: dict | None = None, session: bool = False, timeout: float = 60
    ) -> Any:
        self._next_id += 1
        message: dict[str, Any] = {"id": self._next_id, "method": method, "params": params or {}}
        if session:
            message["sessionId"] = self.session
        os.write(self._to_browser, json.dumps(message).encode() + b"\0")
        deadline = time.monotonic() + timeout
        while True:
            reply = self._read_message(deadline)
            if reply.get("id") == self._next_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})
            self.events.append(reply)

    def wait_for_event(self, method: str, timeout: float = 60) -> dict[str, Any]:
        deadline = time.monotonic() + timeout
        for event in self.events:
            if event.get("method") == method:
                return event
        while True:
            event = self._read_message(deadline)
            self.events.append(event)
            if event.get("method") == method:
                return event

    def open(self, url: str) -> None:
        self.events.clear()
        self.send("Page.navigate", {"url": url}, session=True)
        self.wait_for_event("Page.loadEventFired")

    def evaluate(self, expression: str, await_promise: bool = False) -> Any:
        result = self.send(
            "Runtime.evaluate",
            {"expression": expression, "returnByValue": True, "awaitPromise": await_promise},
            session=True,
        )
        if "exceptionDetails" in result:
            raise RuntimeError(f"{expression}: {result['exceptionDetails']}")
        return result["result"].get("value")

    def click(self, x: float, y: float) -> None:
        """A real mouse click at page coordinates (press and release), as a user makes it."""
        for kind in ("mousePressed", "mouseReleased"):
            self.send(
                "Input.dispatchMouseEvent",
                {"type": kind, "x": x, "y": y, "button": "left", "clickCount": 1},
                session=True,
            )

    def screenshot(self, full_page: bool = False) -> bytes:
        params: dict[str, Any] = {"format": "png"}
        if full_page:
            params["captureBeyondViewport"] = True
        return base64.b64decode(self.send("Page.captureScreenshot", params, session=True)["data"])

    def errors(self) -> list[str]:
        """Console errors, uncaught exceptions and browser log errors seen so far."""
        found = []
        for event in self.events:
            method, params = event.get("method"), event.get("params", {})
            if method == "Runtime.exceptionThrown":
                found.append(json.dumps(params.get("exceptionDetails")))
            elif method == "Runtime.consoleAPICalled" and params.get("type") in ("error", "assert"):
                found.append(json.dumps(params.get("args")))
            elif method == "Log.entryAdded" and params.get("entry", {}).get("level") == "error":
                found.append(json.dumps(params["entry"]))
        return found

    def requests_off_page(self) -> list[str]:
        return [
            event["params"]["request"]["url"]
            for event in self.events
            if event.get("method") == "Network.requestWillBeSent"
            and not event["params"]["request"]["url"].startswith(("file:", "data:", "about:"))
        ]

    def close(self) -> None:
        with contextlib.suppress(RuntimeError, TimeoutError, OSError):
            self.send("Browser.close", timeout=10)
        try:
            self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        os.close(self._to_browser)
        os.close(self._from_browser)
        self.log.close()


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    executable = chromium_path()
    if executable is None:
        pytest.skip("no chromium: apt-get install chromium")
    instance = Browser(executable, tmp_path_factory.mktemp("chromium-profile"))
    yield instance
    instance.close()


# ---------------------------------------------------------------------------------------------------------
# Result folders to report on


def _apf(*args: str) -> int:
    result = CliRunner().invoke(app, list(args))
    return result.exit_code


@pytest.fixture(scope="module")
def batch_results(tmp_path_factory) -> Path:
    """A real batch: three scenarios, two planners each, with pictures; classic gets stuck in the u-cup
    (the scenario expects that) and classic on single-cylinder breaks an expectation added here; one
    file does not validate."""
    folder = tmp_path_factory.mktemp("report")
    scenarios = folder / "scenarios"
    scenarios.mkdir()
    for name in ("u-cup.yaml", "open-field.yaml"):
        shutil.copy(ROOT / "scenarios" / name, scenarios / name)
    text = (ROOT / "scenarios" / "single-cylinder.yaml").read_text()
    # An expectation classic cannot meet: 1 s to cross the workspace.
    text = re.sub(r"(?m)^expect:.*\n((?:[ \t]+.*\n)*)", "", text)
    text += "expect:\n  classic: {max_time: 1.0}\n"
    (scenarios / "single-cylinder.yaml").write_text(text)
    (scenarios / "broken.yaml").write_text("version: 1\nname: broken\nworkspace: {bounds: [0, 0, 10]}\n")
    code = _apf(
        "batch", str(scenarios), "--planners", "classic,potential-flow", "--out", str(folder / "out"),
        "--plots", "-j", "1",
    )  # fmt: skip
    assert code == 2  # the broken file (after the valid ones ran; the added expectation fails too)
    return folder / "out"


def test_report_reads_every_run_of_the_batch_with_its_metrics(batch_results):
    results = read_results([batch_results])
    assert len(results.runs) == 6
    summary = json.loads((batch_results / "batch" / "summary.json").read_text())
    for run, row in zip(results.runs, summary["runs"], strict=True):
        assert (run.scenario, run.planner) == (row["scenario"], row["planner"])
        assert run.metrics["path_length"] == row["path_length"]
        assert run.failures == row["expectations_failed"]
        assert run.picture is not None and run.picture.is_file()
    assert [bad.source for bad in results.invalid] == [
        str(batch_results.parent / "scenarios" / "broken.yaml")
    ]
    assert any("bounds" in problem for problem in results.invalid[0].problems)
    failed = [run for run in results.runs if run.failed]
    assert [(r.scenario, r.planner) for r in failed] == [("single-cylinder", "classic")]
    assert "max_time: expected <= 1.0, measured" in failed[0].failures[0]


def test_the_per_planner_aggregate_agrees_with_the_batch_summary_aggregate(batch_results):
    from apfcli.app.reports import aggregate
    from apfcli.html_report import planner_summaries

    rows = json.loads((batch_results / "batch" / "summary.json").read_text())["runs"]
    expected = {a.planner: a for a in aggregate(rows)}
    mine = planner_summaries(read_results([batch_results]).runs)
    assert [s.planner for s in mine] == ["classic", "potential-flow"]
    for summary in mine:
        theirs = expected[summary.planner]
        assert (summary.runs, summary.reached, summary.collisions) == (
            theirs.runs,
            theirs.successes,
            theirs.collisions,
        )
        assert (summary.ratio_median, summary.ratio_iqr) == (theirs.ratio_median, theirs.ratio_iqr)
        assert (summary.time_median, summary.time_iqr) == (theirs.time_median, theirs.time_iqr)
    classic = mine[0]
    assert classic.reached == 2 and classic.failed == 1  # stuck in the u-cup; too slow on single-cylinder


def test_report_page_is_self_contained_and_puts_failures_first(batch_results, tmp_path):
    out = write_report([batch_results], tmp_path / "report.html", "apf report results")
    text = out.read_text()
    # No resource from the network: no http(s) URL in any src or href, no external script or style.
    assert not re.search(r"""(src|href)=["']?(https?:)?//""", text)
    assert "<link" not in text and "<script src" not in text
    assert text.count('src="data:image/') >= 12  # a thumbnail and a card picture per run
    failures = text.index('id="failures"')
    first_failure = text.index("max_time: expected &lt;= 1.0", failures)
    assert (
        failures < text.index("broken.yaml</b> does not validate") < first_failure < text.index('id="table"')
    )
    # The first table row and the first card are the failed run.
    body = text[text.index("<tbody>", text.index('id="runs"')) :]
    first_row = re.search(r'data-scenario="([^"]+)" data-planner="([^"]+)"', body)
    assert first_row is not None and first_row.groups() == ("single-cylinder", "classic")
    # Runs are numbered in batch order (files sorted: open-field, single-cylinder, u-cup; classic first).
    assert re.search(r'<details class="card" id="(run-\d+)"', text).group(1) == "run-2"
    assert f"apf {__version__}" in text and "apf report results" in text


def test_large_batches_keep_full_pictures_inline_for_failed_runs_only(batch_results, tmp_path, monkeypatch):
    import apfcli.html_report as html_report

    monkeypatch.setattr(html_report, "FULL_PICTURES_MAX_RUNS", 3)  # the 6 runs count as a large batch
    text = write_report([batch_results], tmp_path / "report.html", "apf report out").read_text()
    assert text.count('<img class="full"') == 1  # the failed run's
    assert text.count('<img class="thumb"') == 6 + 5  # the table, 5 cards
    assert text.count('<img class="mid"') == 1  # beside the failure
    links = re.findall(r'<a href="([^"]+)">path.png</a> \(beside this report\)', text)
    assert len(links) == 5
    assert all((tmp_path / link).resolve().is_file() for link in links)  # relative to the report


def test_a_run_folder_without_pictures_is_drawn_from_its_trajectory(tmp_path):
    out = tmp_path / "out"
    assert _apf("run", str(ROOT / "scenarios" / "open-field.yaml"), "--no-plot", "--out", str(out)) == 0
    results = read_results([out])
    assert len(results.runs) == 1 and results.runs[0].failures is None  # no summary: not checked
    text = write_report([out], tmp_path / "r.html", "apf report out").read_text()
    assert "<polyline" in text and "not checked" in text


def test_a_run_folder_overwritten_by_another_run_is_not_shown_as_this_run(batch_results, tmp_path):
    copy = tmp_path / "out"
    shutil.copytree(batch_results, copy)
    metrics_path = copy / "u-cup" / "classic" / "metrics.json"
    metrics = json.loads(metrics_path.read_text())
    metrics.update(scenario_hash="0123456789abcdef", path_length=1.0)  # as a later run of other content
    metrics_path.write_text(json.dumps(metrics))
    results = read_results([copy])
    run = next(r for r in results.runs if (r.scenario, r.planner) == ("u-cup", "classic"))
    summary_row = next(
        r
        for r in json.loads((copy / "batch" / "summary.json").read_text())["runs"]
        if r["scenario"] == "u-cup" and r["planner"] == "classic"
    )
    assert run.folder is None and run.picture is None
    assert run.metrics["path_length"] == summary_row["path_length"] != 1.0  # the summary's numbers
    assert any("u-cup · classic" in note and "later run" in note for note in results.notes)


def test_a_relative_scenario_path_is_found_from_the_folders_above_the_results(tmp_path, monkeypatch):
    project = tmp_path / "project"
    (project / "scenarios").mkdir(parents=True)
    shutil.copy(ROOT / "scenarios" / "u-cup.yaml", project / "scenarios")
    monkeypatch.chdir(project)
    assert _apf("batch", "scenarios", "--out", "results/nightly", "-j", "1") == 0
    monkeypatch.chdir(tmp_path)  # elsewhere: "scenarios/u-cup.yaml" is not here
    run = read_results([project / "results" / "nightly"]).runs[0]
    assert run.source == "scenarios/u-cup.yaml"
    assert run.info.note == "" and run.info.goal == (20.0, 7.0) and run.info.max_time == 120.0
    assert run.info.description.startswith("A U-shaped")
    # A different file at that place is not taken for the run's scenario.
    text = (project / "scenarios" / "u-cup.yaml").read_text().replace("[20, 7]", "[20, 8]")
    (project / "scenarios" / "u-cup.yaml").write_text(text)
    changed = read_results([project / "results" / "nightly"]).runs[0].info
    assert "has changed since this run" in changed.note and changed.goal == (20.0, 8.0)


def test_compare_results_bring_their_overlay_figure(tmp_path):
    out = tmp_path / "out"
    scenario = str(ROOT / "scenarios" / "u-cup.yaml")
    assert (
        _apf("compare", scenario, "--planners", "classic,potential-flow", "--out", str(out), "-j", "1") == 0
    )
    results = read_results([out])
    assert [(r.planner, r.metrics["status"], r.failures) for r in results.runs] == [
        ("classic", "stuck", []),  # as the scenario expects
        ("potential-flow", "reached", []),
    ]
    assert results.figures == [("u-cup: every planner's path", out / "u-cup" / "compare.png")]
    text = write_report([out], tmp_path / "r.html", "apf report out").read_text()
    assert "u-cup: every planner&#x27;s path" in text


def test_results_that_are_not_there_are_named_in_the_error(tmp_path):
    with pytest.raises(ResultsError, match=r"nothing-here: no such file or folder"):
        read_results([tmp_path / "nothing-here"])
    (tmp_path / "empty").mkdir()
    with pytest.raises(ResultsError, match=r"empty: no apf results here"):
        read_results([tmp_path / "empty"])
    broken = tmp_path / "broken" / "batch"
    broken.mkdir(parents=True)
    (broken / "summary.json").write_text("{not json")
    with pytest.raises(ResultsError, match=r"summary.json: not valid JSON"):
        read_results([tmp_path / "broken"])


def test_the_report_command_writes_the_page_and_refuses_bad_input(batch_results, tmp_path):
    result = CliRunner().invoke(app, ["report", str(batch_results), "-o", str(tmp_path / "r.html")])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "r.html").stat().st_size > 10_000
    result = CliRunner().invoke(app, ["report", str(tmp_path / "missing"), "-o", str(tmp_path / "x.html")])
    assert result.exit_code == 2
    assert "missing: no such file or folder" in result.output
    assert "Traceback" not in result.output and not (tmp_path / "x.html").exists()


# ---------------------------------------------------------------------------------------------------------
# In the browser


@pytest.fixture(scope="module")
def report_page(batch_results, tmp_path_factory) -> Path:
    return write_report([batch_results], tmp_path_factory.mktemp("page") / "report.html", "apf report out")


def test_the_page_loads_without_errors_and_lists_every_run(browser, report_page, batch_results):
    browser.send("Network.enable", session=True)
    browser.open(report_page.as_uri())
    assert browser.errors() == []
    assert browser.requests_off_page() == []
    assert browser.evaluate("document.querySelectorAll('#runs tbody tr').length") == 6
    assert browser.evaluate("document.querySelectorAll('details.card').length") == 6
    # Every inline picture decodes (decode() rejects for a broken data URI) to its stated size.
    sizes = browser.evaluate(
        "Promise.all(Array.from(document.images).map(i => { i.loading = 'eager';"
        " return i.decode().then(() => [i.className, i.naturalWidth]); }))",
        await_promise=True,
    )
    assert sorted(w for kind, w in sizes if kind == "thumb") == [160] * 6  # the table
    assert [w for kind, w in sizes if kind == "mid"] == [480]  # beside the failure
    assert sorted(w for kind, w in sizes if kind == "full") == [900] * 6


def _column(browser: Browser, header: str) -> list[str]:
    return browser.evaluate(
        f"""(() => {{
          const table = document.getElementById('runs');
          const k = Array.from(table.tHead.rows[0].cells).findIndex(c => c.textContent.trim().startsWith({json.dumps(header)}));
          return Array.from(table.tBodies[0].rows).map(r => r.cells[k].getAttribute('data-v'));
        }})()"""
    )


def _click_header(browser: Browser, header: str) -> None:
    box = browser.evaluate(
        f"""(() => {{
          const th = Array.from(document.querySelectorAll('#runs th')).find(c => c.textContent.trim().startsWith({json.dumps(header)}));
          th.scrollIntoView();
          const r = th.getBoundingClientRect();
          return [r.left + r.width / 2, r.top + r.height / 2];
        }})()"""
    )
    browser.click(*box)


def test_clicking_a_header_sorts_the_runs_up_then_down(browser, report_page):
    browser.open(report_page.as_uri())
    before = [float(v) for v in _column(browser, "path m")]
    _click_header(browser, "path m")
    ascending = [float(v) for v in _column(browser, "path m")]
    assert ascending == sorted(before) and ascending != before
    _click_header(browser, "path m")
    descending = [float(v) for v in _column(browser, "path m")]
    assert descending == sorted(before, reverse=True)
    _click_header(browser, "planner")
    assert _column(browser, "planner") == ["classic"] * 3 + ["potential-flow"] * 3
    # Runs without a value (the ratio of the run stuck in the u-cup) stay last both ways.
    for _ in range(2):
        _click_header(browser, "× shortest")
        ratios = _column(browser, "× shortest")
        assert ratios[-1] == "" and "" not in ratios[:-1]
    assert [float(v) for v in ratios[:-1]] == sorted((float(v) for v in ratios[:-1]), reverse=True)
    assert browser.errors() == []


def test_filters_show_only_the_chosen_planner_and_status(browser, report_page):
    browser.open(report_page.as_uri())
    visible = "Array.from(document.querySelectorAll('#runs tbody tr')).filter(r => !r.hidden).length"
    browser.evaluate(
        "(() => { const s = document.getElementById('f-planner'); s.value = 'classic';"
        " s.dispatchEvent(new Event('change')); })()"
    )
    assert browser.evaluate(visible) == 3
    browser.evaluate(
        "(() => { const s = document.getElementById('f-status'); s.value = 'stuck';"
        " s.dispatchEvent(new Event('change')); })()"
    )
    assert browser.evaluate(visible) == 1  # classic in the u-cup
    assert browser.evaluate("document.getElementById('shown').textContent") == "1"


def test_a_screenshot_of_the_page_is_not_blank(browser, report_page):
    from PIL import Image

    browser.open(report_page.as_uri())
    picture = np.asarray(Image.open(io.BytesIO(browser.screenshot())).convert("L"), dtype=float)
    assert picture.shape == (900, 1280)
    assert picture.std() > 20  # a blank or single-colour page has none
    assert (picture < 100).mean() > 0.02  # text, the header bar and pictures are dark somewhere
