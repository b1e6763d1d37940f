"""``flexjoint app`` served for real: the command, its HTTP guard, and the page in headless Chromium.

Needs the optional extra ``flexjoint[app]`` (Dash) and, for the browser tests, the system's
Chromium and ChromeDriver (``apt-get install -y chromium chromium-driver``); without them
the tests are skipped with the reason. Every number the page shows is checked against an
independent computation: ``flexjoint simulate --json`` on a gains file written here by
hand from the values the page shows, and the study file the Tune button wrote. The redraw
latency is recorded (``record_property``), not asserted: ``benchmarks/bench_app.py``
measures it.
"""

from __future__ import annotations

import json
import os
import queue
import re
import signal
import socket
import subprocess
import sys
import threading
import urllib.error
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("dash", reason="flexjoint app needs its optional extra: pip install 'flexjoint[app]'")

from flexjoint.app import AppServer, create_app
from flexjoint.cli import main
from flexjoint.errors import ConfigError
from flexjoint.tuning import load_study

SRC = str(Path(__file__).resolve().parents[1] / "src")


# --------------------------------------------------------------------------- the command


def _start(tmp_path: Path, *extra: str) -> tuple[subprocess.Popen[str], str, list[str], threading.Thread]:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([SRC, os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.Popen([sys.executable, "-m", "flexjoint", "app", "--port", "0", "--no-browser",
                             "--dir", str(tmp_path / "files"), *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    lines: queue.Queue[str] = queue.Queue()
    seen: list[str] = []

    def read() -> None:
        for ln in proc.stdout or []:
            seen.append(ln)
            lines.put(ln)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    while True:
        try:
            line = lines.get(timeout=240)
        except queue.Empty:
            proc.kill()
            pytest.fail("flexjoint app did not start serving within 240 s")
        m = re.search(r"serving (http://\S+/)", line)
        if m:
            return proc, m.group(1), seen, reader


def _get(url: str, **headers: str) -> tuple[int, str]:
    req = urllib.request.Request(url, headers=headers)
    try:
        with urllib.request.urlopen(req, timeout=30) as resp:
            return resp.status, resp.read().decode("utf-8")
    except urllib.error.HTTPError as exc:
        return exc.code, ""


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_the_command_serves_the_page_and_stops_on_a_signal(tmp_path: Path, sig: int) -> None:
    proc, url, out, reader = _start(tmp_path)
    try:
        assert url.startswith("http://127.0.0.1:")
        status, body = _get(url)
        assert status == 200
        title = re.search(r"<title>(.*?)</title>", body)
        assert title is not None and "flexjoint" in title.group(1)
        port = int(url.rsplit(":", 1)[1].strip("/"))
        # Another site's page cannot reach the bench (DNS rebinding, cross-site requests).
        assert _get(url, Host=f"attacker.example:{port}")[0] == 403
        assert _get(url + "_dash-layout", Origin="http://attacker.example")[0] == 403
        assert _get(url + "_dash-layout", Host=f"localhost:{port}")[0] == 200
        proc.send_signal(sig)
        assert proc.wait(timeout=60) == 0
        reader.join(10)
        err = proc.stderr.read() if proc.stderr else ""
        assert "stopping" in "".join(out) and "Traceback" not in err
        with pytest.raises(OSError), socket.create_connection(("127.0.0.1", port), timeout=2):
            pass
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def test_bad_command_lines_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "file").write_text("x")
    assert main(["app", "--no-browser", "--dir", str(tmp_path / "file")]) == 2
    assert "not a folder" in capsys.readouterr().err
    assert main(["app", "--no-browser", "--plant", str(tmp_path / "missing.toml")]) == 2
    assert "plant file" in capsys.readouterr().err
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        with pytest.raises(ConfigError, match="another --port"):
            AppServer(create_app(folder=tmp_path), "127.0.0.1", port)


# --------------------------------------------------------------------------- the page


def _id(**parts: str) -> str:
    """CSS selector of a Dash component with a dictionary id."""
    return "[id='" + json.dumps(parts, sort_keys=True, separators=(",", ":")) + "']"


def _wait(driver: Any, predicate: Any, timeout: float = 60.0) -> Any:
    from selenium.webdriver.support.ui import WebDriverWait

    return WebDriverWait(driver, timeout, poll_frequency=0.02).until(predicate)


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("app-files")


@pytest.fixture(scope="module")
def url(folder: Path) -> Iterator[str]:
    with AppServer(create_app(folder=folder), "127.0.0.1", 0) as server:
        yield server.url


@pytest.fixture(scope="module")
def browser(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    from flexjoint.app.browser import chromium_driver

    try:
        driver = chromium_driver(width=1500, height=1400, profile=tmp_path_factory.mktemp("chromium"))
    except ConfigError as exc:
        pytest.skip(f"no headless Chromium for the browser tests: {exc}")
    yield driver
    driver.quit()


class Page:
    """The bench in the browser: find, read and set its controls."""

    def __init__(self, driver: Any, url: str) -> None:
        from selenium.webdriver.common.by import By

        self.d = driver
        self.by = By
        driver.get(url)
        _wait(driver, lambda d: d.find_elements(By.CSS_SELECTOR, "[role=slider]"))
        _wait(driver, lambda d: d.find_elements(By.ID, "metric-cost"))
        self.controller = "fuzzy-fuzzy"

    def css(self, selector: str) -> Any:
        return self.d.find_element(self.by.CSS_SELECTOR, selector)

    def cost(self) -> str:
        return str(self.css("#metric-cost").get_attribute("data-value"))

    def gain_box(self, name: str) -> Any:
        return self.css(_id(type="gain-text", controller=self.controller, name=name))

    def gain_error(self, name: str) -> str:
        return str(self.css(_id(type="gain-error", controller=self.controller, name=name)).text)

    def gains(self) -> dict[str, float]:
        boxes = self.d.find_elements(self.by.CSS_SELECTOR, f"[id*='\"controller\":\"{self.controller}\"']"
                                                           "[id*='gain-text']")
        return {json.loads(str(b.get_attribute("id")))["name"]: float(str(b.get_attribute("value"))) for b in boxes}

    def thumb(self, name: str) -> Any:
        return self.css(_id(type="gain-slider", controller=self.controller, name=name) + " [role=slider]")

    def type_into(self, element: Any, text: str) -> None:
        from selenium.webdriver.common.keys import Keys

        element.send_keys(Keys.CONTROL, "a")
        element.send_keys(Keys.BACKSPACE)
        element.send_keys(text, Keys.ENTER)

    def field(self, key: str) -> Any:
        return self.css(_id(type="field", key=key))

    def field_error(self, key: str) -> str:
        return str(self.css(_id(type="field-error", key=key)).text)

    def choose_controller(self, name: str) -> None:
        self.css("#controller").click()
        option = _wait(self.d, lambda d: [e for e in d.find_elements(self.by.CSS_SELECTOR, "[role=option]")
                                          if e.text.strip() == name])
        option[0].click()
        self.controller = name
        _wait(self.d, lambda d: d.find_elements(self.by.CSS_SELECTOR, _id(type="gain-text", controller=name,
                                                                           name=self.first_gain())))
        _wait(self.d, lambda d: f"current ({name})" in d.find_element(self.by.ID, "metrics").text)

    def first_gain(self) -> str:
        return "kp" if self.controller == "single-pd" else "kp1"


def gains_file(path: Path, controller: str, g: dict[str, float]) -> Path:
    """The gains file of docs/method.md §8, written by hand (not with flexjoint's writer)."""
    lines = [f"{k} = {g[k]!r}" for k in ("kp1", "kd1", "kp2", "kd2", "kp", "kd") if k in g]
    for flr in ("flr1", "flr2"):
        if f"{flr}_kp_l" in g:
            lines += [f"[{flr}]", f"kp = [{g[flr + '_kp_l']!r}, {g[flr + '_kp_u']!r}]",
                      f"kd = [{g[flr + '_kd_l']!r}, {g[flr + '_kd_u']!r}]"]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def simulate_json(capsys: pytest.CaptureFixture[str], *argv: str) -> dict[str, Any]:
    capsys.readouterr()
    assert main(["simulate", "--json", *argv]) == 0
    return json.loads(capsys.readouterr().out)


def test_the_page_loads_with_its_title_controls_and_the_published_cost(
        browser: Any, url: str, capsys: pytest.CaptureFixture[str]) -> None:
    page = Page(browser, url)
    assert "flexjoint" in browser.title
    from flexjoint.app.bench import controller_controls

    sliders = [p for p in controller_controls("fuzzy-fuzzy").parameters if p.has_slider]
    assert len(sliders) == 12  # kp1 … kd2 and the eight FLR bounds
    assert len(browser.find_elements(page.by.CSS_SELECTOR, "[role=slider]")) == len(sliders)
    assert float(page.cost()) == simulate_json(capsys)["cost"]
    assert page.css("#stability-badge").get_attribute("data-status") == "stable"
    options = [o.get_attribute("value") for o in browser.find_elements(page.by.CSS_SELECTOR, "#ref_kind input")]
    assert options == ["step", "sine", "square"]


def test_moving_a_gain_slider_shows_the_cost_flexjoint_simulate_gives(
        browser: Any, url: str, tmp_path: Path, capsys: pytest.CaptureFixture[str],
        record_property: Any) -> None:
    from selenium.webdriver.common.keys import Keys

    page = Page(browser, url)
    before = page.cost()
    browser.execute_script("""
        window.__fjT = {};
        document.addEventListener('keydown', function () { window.__fjT.key = performance.now(); }, true);
        document.querySelector('#response .js-plotly-plot').on('plotly_afterplot', function () {
            if (window.__fjT.key !== undefined && window.__fjT.drawn === undefined) {
                window.__fjT.drawn = performance.now(); } });""")
    thumb = page.thumb("kp1")
    thumb.click()
    thumb.send_keys(Keys.ARROW_RIGHT)
    thumb.send_keys(Keys.ARROW_RIGHT)
    _wait(browser, lambda d: page.gain_box("kp1").get_attribute("value") == "52.4")
    _wait(browser, lambda d: page.cost() != before)
    g = page.gains()
    assert g["kp1"] == 52.4 and g["kd1"] == 10.18
    want = simulate_json(capsys, "--gains", str(gains_file(tmp_path / "g.toml", "fuzzy-fuzzy", g)))
    _wait(browser, lambda d: page.cost() == repr(want["cost"]))
    shown = page.css("#metric-peak-torque").get_attribute("data-value")
    assert float(str(shown)) == want["peak_torque"]
    latency = browser.execute_script("return window.__fjT.drawn - window.__fjT.key")
    record_property("redraw_latency_ms_two_key_presses", latency)


def test_invalid_entries_are_shown_next_to_their_control_and_the_server_keeps_serving(
        browser: Any, url: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from selenium.webdriver.common.keys import Keys

    page = Page(browser, url)
    cost = page.cost()
    page.type_into(page.gain_box("kd1"), "nan")
    _wait(browser, lambda d: page.gain_error("kd1"))
    assert page.gain_error("kd1") == "kd1: NaN is not a value; give a finite number"
    page.type_into(page.gain_box("kd1"), "500")
    _wait(browser, lambda d: "outside" in page.gain_error("kd1"))
    assert page.gain_error("kd1") == "kd1 = 500 is outside [0, 30]"
    assert page.cost() == cost and page.gain_error("kp1") == ""
    page.type_into(page.field("ref_amplitude"), "one")
    _wait(browser, lambda d: page.field_error("ref_amplitude"))
    assert page.field_error("ref_amplitude") == "reference amplitude: 'one' is not a number"
    _wait(browser, lambda d: "fix the marked entries" in d.find_element(page.by.ID, "timing").text)
    page.type_into(page.field("delay"), "2.5")
    _wait(browser, lambda d: page.field_error("delay"))
    assert "not a whole number" in page.field_error("delay")
    assert "Traceback" not in browser.page_source
    # Valid values again: the messages go, and the page redraws.
    page.type_into(page.field("ref_amplitude"), "0.5")
    page.type_into(page.field("delay"), "0")
    page.type_into(page.gain_box("kd1"), "12")
    _wait(browser, lambda d: not page.gain_error("kd1") and not page.field_error("ref_amplitude"))
    _wait(browser, lambda d: page.cost() != cost)
    g = page.gains()
    assert g["kd1"] == 12.0
    want = simulate_json(capsys, "--gains", str(gains_file(tmp_path / "g.toml", "fuzzy-fuzzy", g)),
                         "--ref-amplitude", "0.5")
    _wait(browser, lambda d: page.cost() == repr(want["cost"]))
    thumb = page.thumb("kp2")
    thumb.click()
    thumb.send_keys(Keys.ARROW_LEFT)
    _wait(browser, lambda d: page.cost() != repr(want["cost"]))


def test_switching_controller_and_pinning_the_current_gains(browser: Any, url: str,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    from selenium.webdriver.common.keys import Keys

    page = Page(browser, url)
    page.choose_controller("pd-pd")
    assert sorted(page.gains()) == ["kd1", "kd2", "kp1", "kp2"]
    published = simulate_json(capsys, "--controller", "pd-pd")["cost"]
    _wait(browser, lambda d: page.cost() == repr(published))
    page.css("#pin-current").click()
    _wait(browser, lambda d: "pinned pd-pd" in d.find_element(page.by.ID, "metrics").text)
    thumb = page.thumb("kd2")
    thumb.click()
    thumb.send_keys(Keys.ARROW_RIGHT)
    _wait(browser, lambda d: page.cost() != repr(published))
    assert page.css("#pinned-cost").get_attribute("data-value") == repr(published)
    page.css("#pin-published").click()
    _wait(browser, lambda d: "published gains (pd-pd)" in d.find_element(page.by.ID, "metrics").text)


def test_export_writes_a_gains_file_simulate_reads_and_never_overwrites_unasked(
        browser: Any, url: str, folder: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from selenium.webdriver.common.keys import Keys

    page = Page(browser, url)
    thumb = page.thumb("flr1_kp_l")
    thumb.click()
    thumb.send_keys(Keys.ARROW_LEFT)
    _wait(browser, lambda d: page.gain_box("flr1_kp_l").get_attribute("value") == "15.26")
    cost = page.cost()
    page.css("#export-name").send_keys("bench-export")
    page.css("#export").click()
    status = page.css("#export-status")
    _wait(browser, lambda d: status.find_elements(page.by.CSS_SELECTOR, "span[data-state]"))
    span = status.find_element(page.by.CSS_SELECTOR, "span")
    assert span.get_attribute("data-state") == "written", status.text
    path = Path(str(span.get_attribute("data-path")))
    assert path == folder / "bench-export.toml"
    assert repr(simulate_json(capsys, "--gains", str(path))["cost"]) == cost
    text = path.read_text()
    page.css("#export").click()
    _wait(browser, lambda d: "already exists" in status.text)
    assert path.read_text() == text
    page.css("#export-overwrite input").click()
    page.css("#export").click()
    _wait(browser, lambda d: status.find_element(page.by.CSS_SELECTOR, "span").get_attribute("data-state")
          == "written")
    assert sorted(p.name for p in folder.iterdir() if p.name.startswith(".")) == []


@pytest.mark.slow
def test_the_tune_button_finishes_a_small_study(browser: Any, url: str, folder: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    page = Page(browser, url)
    page.choose_controller("pd-pd")
    budget = page.css("#tune-budget")
    page.type_into(budget, "6")
    page.css("#tune-start").click()
    _wait(browser, lambda d: d.find_element(page.by.CSS_SELECTOR, "#tune-status span")
          .get_attribute("data-state") != "idle")
    _wait(browser, lambda d: d.find_element(page.by.CSS_SELECTOR, "#tune-status span")
          .get_attribute("data-state") in ("done", "failed", "cancelled"), timeout=300)
    state = page.css("#tune-status span")
    assert state.get_attribute("data-state") == "done", state.text
    assert page.css("#tune-progress").get_attribute("value") == "6"
    command = page.css("#tune-command").text
    study = Path(re.search(r"--study (\S+)", command).group(1))  # type: ignore[union-attr]
    assert study.parent == folder and study.name == "pd-pd-safe-bo-seed0.db"
    res = load_study(study)
    assert res.episodes == 6
    page.css("#tune-apply").click()
    _wait(browser, lambda d: page.gains() == res.best_params)
    _wait(browser, lambda d: page.cost() == repr(res.best_cost))
    assert f"{res.best_cost:.6g}" in state.text
