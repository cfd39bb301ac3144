"""The browser tests' gate: Debian's chromium driven by playwright, skipped where either is
missing, failed where they must be there.

``.ci/run`` sets ``SVP_REQUIRE_BROWSER=1`` (it installs chromium from .ci/apt-packages.txt and
playwright with the test extras): a missing browser there is a broken set-up to report, not a
reason to skip the kiosk's browser tests. ``SVP_CHROMIUM`` names another chromium binary.
"""

from __future__ import annotations

import functools
import importlib.util
import os
import shutil
from collections.abc import Callable
from typing import Any

import pytest

CHROMIUM = os.environ.get("SVP_CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"
REQUIRED = os.environ.get("SVP_REQUIRE_BROWSER", "") not in ("", "0")


def browser_status() -> str | None:
    """None when a browser test can run here, else why not (one line)."""
    if importlib.util.find_spec("playwright") is None:
        return "playwright is not installed (pip install -e '.[test]')"
    if not (os.path.isfile(CHROMIUM) and os.access(CHROMIUM, os.X_OK)):
        return f"no chromium at {CHROMIUM} (Debian: apt-get install chromium)"
    return None


BROWSER_PROBLEM = browser_status()


def needs_browser(test: Callable[..., Any]) -> Callable[..., Any]:
    """Mark a test that drives the browser: skip without one, fail without it when required."""
    if BROWSER_PROBLEM is None:
        return test
    if REQUIRED:

        @functools.wraps(test)
        def failing() -> None:
            pytest.fail(
                f"a browser is required here (SVP_REQUIRE_BROWSER is set): {BROWSER_PROBLEM}"
            )

        del failing.__wrapped__  # type: ignore[attr-defined]  # no fixtures: fail, not error
        return failing
    return pytest.mark.skip(reason=BROWSER_PROBLEM)(test)
