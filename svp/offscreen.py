"""pyrender headless: the process's one EGL context, scenes rendered on it, and the pinhole
camera both renderers share (the render backend's segmentation views and the pictures'
perspective views), so the two cannot drift apart.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import threading
from functools import lru_cache
from types import ModuleType
from typing import Any

import numpy as np

from svp.errors import SvpError

#: Debian packages that give pyrender an EGL context on the CPU (Mesa llvmpipe).
EGL_PACKAGES: tuple[str, ...] = (
    "libegl1",
    "libegl-mesa0",
    "libgl1-mesa-dri",
    "libgbm1",
    "libopengl0",
    "libgl1",
)
EGL_HINT = "render backend needs EGL: apt-get install " + " ".join(EGL_PACKAGES)


class RenderUnavailableError(SvpError, RuntimeError):
    """No OpenGL context can be made here (EGL missing): the ray backend still works."""


def import_pyrender() -> ModuleType:
    """Import pyrender headless: EGL platform and the numpy 2 shim must precede the import."""
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    if not hasattr(np, "infty"):
        np.infty = np.inf  # type: ignore[attr-defined]  # pyrender/mesh.py uses the removed name
    try:
        import pyrender
    except Exception as exc:  # ImportError, OSError, OpenGL errors: all mean "no EGL here"
        raise RenderUnavailableError(f"{EGL_HINT} ({type(exc).__name__}: {exc})") from exc
    return pyrender


# One OpenGL context serves the whole process (pyrender's EGL teardown would break any other),
# shared under this lock and released after each render so any thread may render next.
_GL_LOCK = threading.Lock()
_shared_offscreen: Any = None


def _offscreen() -> Any:
    """The process's one OffscreenRenderer (call with ``_GL_LOCK`` held).

    One context per process: pyrender's EGL ``delete()`` terminates the display that every
    context shares, so a second renderer would break the first one's.
    """
    global _shared_offscreen
    if _shared_offscreen is None:
        pyrender = import_pyrender()
        try:
            _shared_offscreen = pyrender.OffscreenRenderer(8, 8)
        except Exception as exc:
            raise RenderUnavailableError(f"{EGL_HINT} ({type(exc).__name__}: {exc})") from exc
    return _shared_offscreen


def _release_context(renderer: Any) -> None:
    """Make the context current nowhere, so the next render may come from another thread."""
    platform = getattr(renderer, "_platform", None)
    display = getattr(platform, "_egl_display", None)
    if display is None:
        return
    from OpenGL.EGL import EGL_NO_CONTEXT, EGL_NO_SURFACE, eglMakeCurrent

    eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT)


def render_scene(
    scene: Any, *, width_px: int, height_px: int, flags: int, seg_node_map: Any = None
) -> np.ndarray:
    """Colour image uint8[h, w, 3] of a pyrender scene on the shared offscreen context."""
    with _GL_LOCK:
        renderer = _offscreen()
        renderer.viewport_width = width_px
        renderer.viewport_height = height_px
        try:
            colour, _depth = renderer.render(scene, flags=flags, seg_node_map=seg_node_map)
        finally:
            _release_context(renderer)
    return np.asarray(colour)


def require_egl() -> None:
    """Raise :class:`RenderUnavailableError` (one line) unless an offscreen context works."""
    with _GL_LOCK:
        _release_context(_offscreen())


#: What the EGL probe runs in its own interpreter: exit 0, or the one-line reason and exit 3.
_PROBE = (
    "import sys\n"
    "from svp.offscreen import RenderUnavailableError, require_egl\n"
    "try:\n"
    "    require_egl()\n"
    "except RenderUnavailableError as exc:\n"
    "    print(exc)\n"
    "    sys.exit(3)\n"
)
PROBE_TIMEOUT_S = 60.0


@lru_cache(maxsize=1)
def egl_status() -> str | None:
    """None when an offscreen context works on this machine, else the reason it does not.

    Asked in a child interpreter, so that asking (test collection, a benchmark's check) leaves
    no GL context, nor Mesa's threads, in this process: only code that renders should host them.
    """
    try:
        probe = subprocess.run(
            [sys.executable, "-c", _PROBE],
            capture_output=True,
            text=True,
            timeout=PROBE_TIMEOUT_S,
            check=False,
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"{EGL_HINT} (the EGL probe did not finish: {exc})"
    if probe.returncode == 0:
        return None
    said = (probe.stdout.strip() or probe.stderr.strip()).splitlines()
    reason = said[-1] if said else f"exit status {probe.returncode}"
    return reason if probe.returncode == 3 else f"{EGL_HINT} (the EGL probe failed: {reason})"


def camera_pose(eye: np.ndarray, forward: np.ndarray, up: np.ndarray) -> np.ndarray:
    """4x4 pose of a pyrender camera (looks down its -z, y up) at ``eye`` facing ``forward``."""
    f = np.asarray(forward, dtype=float)
    f = f / np.linalg.norm(f)
    right = np.cross(f, up)
    if np.linalg.norm(right) < 1e-9:  # looking straight up or down: any right will do
        right = np.cross(f, np.array([1.0, 0.0, 0.0]))
        if np.linalg.norm(right) < 1e-9:
            right = np.cross(f, np.array([0.0, 1.0, 0.0]))
    right = right / np.linalg.norm(right)
    true_up = np.cross(right, f)
    pose = np.eye(4)
    pose[:3, 0] = right
    pose[:3, 1] = true_up
    pose[:3, 2] = -f
    pose[:3, 3] = eye
    return pose


def focal_px(height_px: int, yfov_rad: float) -> float:
    """Focal length in pixels of a pinhole camera with this vertical field of view."""
    return (height_px / 2.0) / math.tan(yfov_rad / 2.0)


def zfar_m(vertices: np.ndarray) -> float:
    """A far clipping plane beyond everything in a scene of these vertices (at least 10 m)."""
    extent = float(np.ptp(vertices, axis=0).max()) if len(vertices) else 1.0
    return max(10.0, 4.0 * extent)
