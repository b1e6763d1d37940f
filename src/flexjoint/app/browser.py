"""Headless Chromium for the bench's browser tests, benchmark and screenshots (Selenium).

Uses the system's Chromium and ChromeDriver (Debian's ``chromium`` and ``chromium-driver``
packages: ``/usr/bin/chromium``, ``/usr/bin/chromedriver``); nothing is downloaded. The
flags keep Chromium from reaching out to the network at start (no background networking,
component updates, sync or QUIC), which a closed machine would refuse.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import weakref
from pathlib import Path
from typing import Any

from ..errors import ConfigError

__all__ = ["CHROMIUM_FLAGS", "chromium_driver", "find_chromium"]

#: Command-line flags of the headless browser.
CHROMIUM_FLAGS: tuple[str, ...] = (
    "--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--disable-quic",
    "--no-first-run", "--no-default-browser-check", "--disable-background-networking",
    "--disable-component-update", "--disable-sync", "--disable-extensions", "--mute-audio",
)


def find_chromium() -> tuple[str, str]:
    """Paths of the Chromium binary and its ChromeDriver.

    ``FLEXJOINT_CHROMIUM`` and ``FLEXJOINT_CHROMEDRIVER`` override the search, which looks
    for ``chromium`` (or ``chromium-browser``, ``google-chrome``) and ``chromedriver`` on
    the ``PATH``.

    Raises
    ------
    ConfigError
        If either is missing (with the Debian install command).
    """
    browser = os.environ.get("FLEXJOINT_CHROMIUM") or next(
        (p for n in ("chromium", "chromium-browser", "google-chrome") if (p := shutil.which(n))), None)
    driver = os.environ.get("FLEXJOINT_CHROMEDRIVER") or shutil.which("chromedriver")
    missing = [what for what, path in (("chromium", browser), ("chromedriver", driver))
               if not path or not Path(path).exists()]
    if missing or browser is None or driver is None:
        raise ConfigError(f"no {' and no '.join(missing)} on this machine; install them with "
                          "'apt-get install -y chromium chromium-driver'")
    return browser, driver


def chromium_driver(*, width: int = 1600, height: int = 1200, profile: str | Path | None = None) -> Any:
    """A Selenium WebDriver for headless Chromium; ``driver.quit()`` it when done.

    Parameters
    ----------
    width, height : int
        Window size, px.
    profile : str or Path, optional
        A new empty user-data folder; by default a temporary one, removed once the driver
        is gone.

    Raises
    ------
    ConfigError
        Selenium, Chromium or ChromeDriver is missing, or the browser does not start.
    """
    try:
        from selenium import webdriver
        from selenium.common.exceptions import WebDriverException
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        raise ConfigError("browser automation needs Selenium: pip install 'flexjoint[test]'") from None
    browser, driver = find_chromium()
    opts = webdriver.ChromeOptions()
    opts.binary_location = browser
    for flag in CHROMIUM_FLAGS:
        opts.add_argument(flag)
    opts.add_argument(f"--window-size={int(width)},{int(height)}")
    own = None if profile is not None else tempfile.mkdtemp(prefix="flexjoint-chromium-")
    opts.add_argument(f"--user-data-dir={profile or own}")
    try:
        drv = webdriver.Chrome(service=Service(driver), options=opts)
    except WebDriverException as exc:
        if own is not None:
            shutil.rmtree(own, ignore_errors=True)
        first = " ".join(str(exc.msg or exc).split())[:300]
        raise ConfigError(f"headless Chromium did not start ({browser}, {driver}): {first}") from None
    if own is not None:
        weakref.finalize(drv, shutil.rmtree, own, True)
    return drv
