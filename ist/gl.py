"""MuJoCo's OpenGL backend: pick it before ``mujoco`` is first imported.

MuJoCo reads ``MUJOCO_GL`` once, when ``mujoco`` is first imported, so :func:`setup_gl` must run
before that. It runs when this module is imported, which is cheap (no mujoco, no numpy):
``ist.envs`` and ``ist.render`` import it at their top, so importing either of them before
``mujoco`` picks the backend. This module imports nothing of ``ist``, so the dependency runs one
way: ``gl`` <- ``envs`` <- ``render``.
"""

from __future__ import annotations

import os
import sys
import warnings

__all__ = ["setup_gl", "loaded_backend"]

_GPU_DEVICES = ("/dev/nvidia0", "/dev/nvidiactl")


def setup_gl() -> str:
    """Choose the MuJoCo OpenGL backend unless the user already set ``MUJOCO_GL``.

    EGL where an NVIDIA GPU is present (``/dev/nvidia0``), OSMesa (software, CPU) on Linux
    otherwise, CGL on macOS. ``PYOPENGL_PLATFORM`` is set to match when unset (EGL and
    OSMesa only). Cheap (two ``os.path.exists`` calls); must run before ``mujoco`` is first
    imported to take effect (it warns when mujoco came first with another backend). Returns
    the backend in use.
    """
    chosen = os.environ.get("MUJOCO_GL")
    if not chosen:
        if sys.platform == "darwin":
            chosen = "cgl"
        elif any(os.path.exists(p) for p in _GPU_DEVICES):
            chosen = "egl"
        else:
            chosen = "osmesa"
        os.environ["MUJOCO_GL"] = chosen
    if chosen in ("egl", "osmesa") and not os.environ.get("PYOPENGL_PLATFORM"):
        os.environ["PYOPENGL_PLATFORM"] = chosen
    loaded = loaded_backend()
    if loaded is not None and loaded != chosen:
        warnings.warn(f"mujoco was imported before ist.gl.setup_gl() and uses MUJOCO_GL={loaded!r} "
                      f"(default: GLFW, which needs a display), not {chosen!r}: import ist.envs or "
                      f"ist.render before mujoco, or set MUJOCO_GL before starting Python", stacklevel=2)
    return chosen


def loaded_backend() -> str | None:
    """The MUJOCO_GL value mujoco read at its import ('' = GLFW), or None if not imported yet."""
    mod = sys.modules.get("mujoco.rendering.classic.gl_context")
    return None if mod is None else getattr(mod, "_MUJOCO_GL", None)


setup_gl()  # cheap; importing ist.gl (or ist.envs, ist.render) before mujoco picks the backend
