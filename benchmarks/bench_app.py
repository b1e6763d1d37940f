"""Redraw latency of ``flexjoint app`` in a real browser: from a slider move to the updated plot.

What is timed: the bench is served in this process (:class:`flexjoint.app.AppServer` on a
free loopback port) and driven by the system's headless Chromium through Selenium. The
``kp1`` slider's handle gets ``--presses`` real key presses (arrow right, then arrow left,
alternating in blocks so the gains stay near the published ones). In the page, a
capture-phase ``keydown`` listener stamps ``performance.now()``, and the plot's
``plotly_afterplot`` event stamps it again once Plotly has drawn the new response: the
difference is the latency a user sees, including the two callbacks (slider → value,
value → simulation, stability verdict and figure), the HTTP round trips, JSON decoding
and Plotly's drawing. The server's own share (simulation, analysis and figure data) is
read from the page (``data-server-ms``).

Configurations, each on a fresh page: the step response of one controller (``pd-pd`` and
``fuzzy-fuzzy``, pinned response off), and the default page (``fuzzy-fuzzy`` with the
published-gains response pinned beside it, i.e. two episodes per redraw).

Printed: median, 90th percentile and maximum latency per configuration, against the
target (≤ 150 ms for the step response of one controller); the machine's load average.
``--screenshot FILE.png`` also saves a picture of the bench (``pd-pd`` at the best gains of
its tuning box, the published gains pinned beside them).

Run from the repository root::

    PYTHONPATH=src python benchmarks/bench_app.py [--output benchmarks/results/app_latency.json]
    PYTHONPATH=src python benchmarks/bench_app.py --screenshot docs/app.png
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from flexjoint.app import AppServer, create_app
from flexjoint.app.browser import chromium_driver

TARGET_MS = 150.0
LISTEN = """
window.__fjLat = {t0: null, lat: []};
document.addEventListener('keydown', function () { window.__fjLat.t0 = performance.now(); }, true);
var gd = document.querySelector('#response .js-plotly-plot');
gd.on('plotly_afterplot', function () {
  var s = window.__fjLat;
  if (s.t0 === null) { return; }
  var now = performance.now();
  var req = performance.getEntriesByType('resource').filter(function (e) {
    return e.name.indexOf('_dash-update-component') >= 0 && e.startTime >= s.t0; });
  var last = req.length ? req[req.length - 1] : null;
  s.lat.push([now - s.t0, last ? last.requestStart - s.t0 : null, last ? last.responseEnd - s.t0 : null, req.length]);
  s.t0 = null;
});
return true;
"""


def _wait(driver: Any, predicate: Any, timeout: float = 60.0) -> Any:
    from selenium.webdriver.support.ui import WebDriverWait

    return WebDriverWait(driver, timeout, poll_frequency=0.01).until(predicate)


def screenshot(url: str, path: Path) -> None:
    """A picture of the bench: pd-pd at the best gains of its tuning box beside the published ones."""
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys

    driver = chromium_driver(width=1600, height=1250)
    try:
        driver.get(url)
        _wait(driver, lambda d: d.find_elements(By.CSS_SELECTOR, "[role=slider]"))
        driver.find_element(By.CSS_SELECTOR, "#controller").click()
        _wait(driver, lambda d: [e for e in d.find_elements(By.CSS_SELECTOR, "[role=option]")
                                 if e.text.strip() == "pd-pd"])[0].click()
        best = {"kp1": "102.6", "kd1": "12", "kp2": "150", "kd2": "9.45"}
        for name, value in best.items():
            box = _wait(driver, lambda d, n=name: d.find_elements(
                By.CSS_SELECTOR, f"[id*='\"controller\":\"pd-pd\"'][id*='\"name\":\"{n}\"'][id*='gain-text']"))[0]
            box.send_keys(Keys.CONTROL, "a")
            box.send_keys(Keys.BACKSPACE)
            box.send_keys(value, Keys.ENTER)
        _wait(driver, lambda d: d.find_element(By.ID, "metric-cost").text.startswith("3.2"))
        driver.find_element(By.CSS_SELECTOR, ".fj-header h1").click()  # no text box in focus
        time.sleep(1.0)  # the last draw
        driver.save_screenshot(str(path))
    finally:
        driver.quit()


def measure(url: str, controller: str, pinned: bool, presses: int) -> dict[str, Any]:
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys

    driver = chromium_driver(width=1600, height=1200)
    try:
        driver.get(url)
        _wait(driver, lambda d: d.find_elements(By.CSS_SELECTOR, "#response .js-plotly-plot"))
        _wait(driver, lambda d: d.find_elements(By.CSS_SELECTOR, "[role=slider]"))
        _wait(driver, lambda d: d.find_elements(By.ID, "metric-cost"))
        if controller != "fuzzy-fuzzy":
            driver.find_element(By.CSS_SELECTOR, "#controller").click()
            option = _wait(driver, lambda d: [e for e in d.find_elements(By.CSS_SELECTOR, "[role=option]")
                                              if e.text.strip() == controller])
            option[0].click()
            _wait(driver, lambda d: d.find_elements(By.CSS_SELECTOR, f"[id*='\"controller\":\"{controller}\"']"))
        if not pinned:
            driver.find_element(By.CSS_SELECTOR, "#show-pinned input").click()
            _wait(driver, lambda d: "pinned: off" in d.find_element(By.ID, "metrics").text)
        time.sleep(0.5)  # let the first draws settle before listening
        driver.execute_script(LISTEN)
        thumb = driver.find_elements(By.CSS_SELECTOR, "[role=slider]")[0]
        thumb.click()
        driver.execute_script("window.__fjLat.lat = []; window.__fjLat.t0 = null;")
        server_ms: list[float] = []
        for k in range(presses):
            key = Keys.ARROW_RIGHT if (k // 5) % 2 == 0 else Keys.ARROW_LEFT
            before = driver.execute_script("return window.__fjLat.lat.length")
            thumb.send_keys(key)
            _wait(driver, lambda d, n=before: d.execute_script("return window.__fjLat.lat.length") > n, 30.0)
            span = driver.find_elements(By.CSS_SELECTOR, "#timing span")
            if span and span[0].get_attribute("data-server-ms"):
                server_ms.append(float(span[0].get_attribute("data-server-ms")))
        rows = driver.execute_script("return window.__fjLat.lat")
        lat = [float(r[0]) for r in rows]
        sent = [float(r[1]) for r in rows if r[1] is not None]
        received = [float(r[2]) for r in rows if r[2] is not None]
        requests = [int(r[3]) for r in rows]
    finally:
        driver.quit()
    lat_sorted = sorted(lat)
    return {
        "controller": controller, "pinned": pinned, "presses": presses, "latency_ms": lat,
        "median_ms": statistics.median(lat), "min_ms": min(lat), "p90_ms": lat_sorted[int(0.9 * (len(lat) - 1))],
        "max_ms": max(lat),
        "server_median_ms": statistics.median(server_ms) if server_ms else None,
        "request_sent_median_ms": statistics.median(sent) if sent else None,
        "response_received_median_ms": statistics.median(received) if received else None,
        "requests_per_move": statistics.median(requests) if requests else None,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presses", type=int, default=40, help="slider moves per configuration")
    parser.add_argument("--output", type=Path, default=None, help="write the measurements as JSON")
    parser.add_argument("--screenshot", type=Path, default=None,
                        help="also save a picture of the bench (pd-pd, best gains of its box, published pinned)")
    args = parser.parse_args(argv)
    configs = [("pd-pd", False), ("fuzzy-fuzzy", False), ("fuzzy-fuzzy", True)]
    with tempfile.TemporaryDirectory() as folder:
        app = create_app(folder=folder)
        with AppServer(app, "127.0.0.1", 0) as server:
            results = [measure(server.url, controller, pinned, args.presses) for controller, pinned in configs]
    if args.screenshot is not None:  # the app as `flexjoint app` starts it (nothing is written)
        with AppServer(create_app(folder="flexjoint-app"), "127.0.0.1", 0) as server:
            screenshot(server.url, args.screenshot)
    load = os.getloadavg()
    print(f"flexjoint app redraw latency, slider move -> plot drawn (headless Chromium, {args.presses} moves each; "
          f"load average {load[0]:.2f}, {os.cpu_count()} CPUs)")
    print(f"{'configuration':<38} {'min ms':>7} {'median ms':>9} {'p90 ms':>7} {'max ms':>7} {'server ms':>9} "
          f"{'sent at':>8} {'back at':>8}")

    def ms(v: float | None) -> str:
        return "—" if v is None else f"{v:.1f}"

    for r in results:
        label = f"{r['controller']}" + (" + pinned published gains" if r["pinned"] else " (one controller)")
        print(f"{label:<38} {r['min_ms']:>7.1f} {r['median_ms']:>9.1f} {r['p90_ms']:>7.1f} {r['max_ms']:>7.1f} "
              f"{ms(r['server_median_ms']):>9} {ms(r['request_sent_median_ms']):>8} "
              f"{ms(r['response_received_median_ms']):>8}")
    print("(sent at / back at: medians of when the redraw request left and its response arrived, ms after the "
          "key press; the rest up to the latency is decoding and drawing in the browser)")
    one = [r for r in results if not r["pinned"]]
    worst = max(r["median_ms"] for r in one)
    print(f"target: median <= {TARGET_MS:g} ms for the step response of one controller: "
          f"{'met' if worst <= TARGET_MS else 'NOT met'} ({worst:.1f} ms)")
    if args.output is not None:
        args.output.parent.mkdir(parents=True, exist_ok=True)
        args.output.write_text(json.dumps({"machine": {"platform": platform.platform(), "cpus": os.cpu_count(),
                                                       "load_average": list(load)},
                                           "target_ms": TARGET_MS, "results": results}, indent=2) + "\n")
        print(f"wrote {args.output}")
    if args.screenshot is not None:
        print(f"wrote {args.screenshot}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
