"""The render tests' EGL gate: skipped where EGL is missing, failed where it must be there.

``.ci/run`` sets ``SVP_REQUIRE_EGL=1`` (it installs the EGL packages): a missing EGL there is
a broken set-up to report, not a reason to skip the render backend's tests.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable
from typing import Any

import pytest

from svp.offscreen import egl_status

EGL_PROBLEM = egl_status()
REQUIRED = os.environ.get("SVP_REQUIRE_EGL", "") not in ("", "0")


def needs_egl(test: Callable[..., Any]) -> Callable[..., Any]:
    """Mark a test that renders: skip without EGL, fail without it when it is required."""
    if EGL_PROBLEM is None:
        return test
    if REQUIRED:

        @functools.wraps(test)
        def failing(*args: Any, **kwargs: Any) -> None:
            pytest.fail(f"EGL is required here (SVP_REQUIRE_EGL is set): {EGL_PROBLEM}")

        return failing
    return pytest.mark.skip(reason=EGL_PROBLEM)(test)
