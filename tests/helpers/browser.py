"""Headless Chromium through Selenium, for the tests and the benchmark of the line view.

Debian's ``chromium`` and ``chromium-driver`` (``/usr/bin/chromium``,
``/usr/bin/chromedriver``) or any on PATH; :func:`browser_missing` says why
there is none, so that the tests can skip with that message.
"""

from __future__ import annotations

import shutil
import time
from pathlib import Path

CHROMIUM_CANDIDATES = ("/usr/bin/chromium", "chromium", "chromium-browser", "google-chrome")
DRIVER_CANDIDATES = ("/usr/bin/chromedriver", "chromedriver")

# Bokeh's document is ready once it exists, has a view on the page and is idle (everything drawn once).
READY_JS = """
const B = window.Bokeh;
if (!B || !B.documents || B.documents.length === 0) return null;
const doc = B.documents[0];
if (!doc.is_idle) return null;
return performance.now();
"""


def _which(candidates) -> str | None:
    for name in candidates:
        found = shutil.which(name) if "/" not in name else (name if Path(name).exists() else None)
        if found:
            return found
    return None


def browser_missing() -> str | None:
    """None where the browser tests can run, else what is missing and how to install it."""
    try:
        import selenium  # noqa: F401  (only asked whether it is installed)
    except ImportError:
        return "selenium is not installed (pip install -e '.[dev]')"
    if _which(CHROMIUM_CANDIDATES) is None or _which(DRIVER_CANDIDATES) is None:
        return "headless Chromium is missing: apt-get install -y chromium chromium-driver (.ci/run does this)"
    return None


def start_chromium(width: int = 1400, height: int = 1000):
    """A headless Chromium WebDriver with its browser log readable."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = _which(CHROMIUM_CANDIDATES)
    for argument in (
        "--headless=new",
        "--no-sandbox",
        "--disable-dev-shm-usage",
        "--disable-gpu",
        f"--window-size={width},{height}",
        "--hide-scrollbars",
        "--force-device-scale-factor=1",
    ):
        options.add_argument(argument)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(_which(DRIVER_CANDIDATES)), options=options)


def open_page(driver, path: str | Path, timeout_s: float = 30.0) -> float:
    """Open a local HTML file and wait for Bokeh's document to be ready.

    Returns
    -------
    float
        Time from navigation start to the first poll that found the document
        idle [ms] (polled every 10 ms, so at most about 10 ms late).
    """
    driver.get(Path(path).resolve().as_uri())
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        ready = driver.execute_script(READY_JS)
        if ready is not None:
            return float(ready)
        time.sleep(0.01)
    raise TimeoutError(f"Bokeh's document did not become ready within {timeout_s} s: {path}")


def console_errors(driver) -> list[str]:
    """Browser log entries at level SEVERE (errors) since the last call."""
    return [entry["message"] for entry in driver.get_log("browser") if entry.get("level") == "SEVERE"]


def page_cpu_metrics(driver) -> dict[str, float]:
    """Chromium's performance counters of the page (CDP ``Performance.getMetrics``) [s where a duration].

    ``ThreadTime`` is the CPU time of the renderer's main thread: unlike the
    time to ready it hardly grows when other processes compete for the cores.
    Call :func:`enable_cpu_metrics` once first.
    """
    return {m["name"]: float(m["value"]) for m in driver.execute_cdp_cmd("Performance.getMetrics", {})["metrics"]}


def enable_cpu_metrics(driver) -> None:
    driver.execute_cdp_cmd("Performance.enable", {"timeDomain": "threadTicks"})
