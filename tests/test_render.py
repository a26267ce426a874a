"""Tests of ist.render: backend choice, frames, GIF/PNG writers and the env gallery."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from ist import envs, gl, render

ROOT = Path(__file__).resolve().parents[1]

W, H = 96, 64


def test_setup_gl_respects_the_user_and_picks_by_hardware(monkeypatch):
    monkeypatch.setattr(gl, "loaded_backend", lambda: None)  # as if mujoco were not imported yet
    monkeypatch.setenv("MUJOCO_GL", "egl")
    assert gl.setup_gl() == "egl"
    monkeypatch.delenv("MUJOCO_GL")
    monkeypatch.delenv("PYOPENGL_PLATFORM", raising=False)
    monkeypatch.setattr(gl.sys, "platform", "linux")
    monkeypatch.setattr(gl.os.path, "exists", lambda p: False)
    assert gl.setup_gl() == "osmesa"
    assert gl.os.environ["MUJOCO_GL"] == "osmesa" and gl.os.environ["PYOPENGL_PLATFORM"] == "osmesa"
    monkeypatch.delenv("MUJOCO_GL")
    monkeypatch.delenv("PYOPENGL_PLATFORM")
    monkeypatch.setattr(gl.os.path, "exists", lambda p: p == "/dev/nvidia0")
    assert render.setup_gl() == "egl"  # still re-exported by ist.render
    monkeypatch.delenv("MUJOCO_GL")
    monkeypatch.delenv("PYOPENGL_PLATFORM")
    monkeypatch.setattr(gl.sys, "platform", "darwin")
    assert gl.setup_gl() == "cgl" and "PYOPENGL_PLATFORM" not in gl.os.environ


def test_setup_gl_warns_when_mujoco_came_first(monkeypatch):
    monkeypatch.setattr(gl, "loaded_backend", lambda: "")  # mujoco imported with MUJOCO_GL unset
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    with pytest.warns(UserWarning, match="mujoco was imported before"):
        assert gl.setup_gl() == "osmesa"


def test_imports_run_one_way_and_pick_the_backend_before_mujoco():
    """gl <- envs <- render: envs never imports render, and importing envs alone picks MUJOCO_GL."""
    code = (
        "import os, sys\n"
        "os.environ.pop('MUJOCO_GL', None); os.environ.pop('PYOPENGL_PLATFORM', None)\n"
        "import ist.envs\n"
        "assert 'ist.render' not in sys.modules, 'ist.envs imported ist.render'\n"
        "import ist.gl, mujoco.rendering.classic.gl_context as ctx\n"
        "print(os.environ['MUJOCO_GL'], ctx._MUJOCO_GL, ist.gl.loaded_backend())\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out[0] == out[1] == out[2] and out[0] in ("osmesa", "egl", "cgl")
    assert "ist.render" not in _imports("ist/envs.py")  # not even inside a function
    assert not any(m == "ist" or m.startswith("ist.") for m in _imports("ist/gl.py"))
    assert "ist.envs" in _imports("ist/render.py")


def _imports(src: str) -> set[str]:
    """Every module an ``import`` statement of ``src`` names, at any depth (``from ist import x`` -> ist.x)."""
    names = set()
    for node in ast.walk(ast.parse((ROOT / src).read_text())):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names |= {node.module} | {f"{node.module}.{a.name}" for a in node.names}
    return names


def test_check_rendering_works_here():
    assert render.check_rendering() == render.os.environ["MUJOCO_GL"]


def test_check_rendering_explains_a_failure(monkeypatch):
    def broken():
        raise RuntimeError("no GL")

    monkeypatch.setattr(render, "_probe_here", broken)
    monkeypatch.setattr(render, "_probe_subprocess", lambda backend, timeout=60.0: "library not found")
    with pytest.raises(RuntimeError, match=r"(?s)Backends tried:.*no GL.*library not found.*libosmesa6"):
        render.check_rendering()


def test_render_frames_shape_count_and_content():
    env = envs.make("hch", render_mode="rgb_array", width=W, height=H)
    calls = []

    def policy(obs):
        calls.append(obs.shape)
        return np.full(6, 0.3)

    frames = render.render_frames(env, policy=policy, steps=10, every=5)
    assert len(frames) == 3 and len(calls) == 10 and calls[0] == (envs.TARGET_OBS_DIM,)
    for f in frames:
        assert f.shape == (H, W, 3) and f.dtype == np.uint8
        assert f.std() > 10  # not blank
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).mean() > 0.5  # the cheetah moved


def test_render_frames_needs_rgb_array():
    env = envs.make("hc")
    with pytest.raises(ValueError, match="render_mode must be 'rgb_array'"):
        render.render_frames(env, steps=1)
    env.close()


def test_save_gif_and_strip(tmp_path):
    frames = [np.full((H, W, 3), 20 * i, dtype=np.uint8) for i in range(7)]
    gif = render.save_gif(frames, tmp_path / "a" / "x.gif", fps=10)
    assert iio.imread(gif).shape == (7, H, W, 3)
    png = render.save_strip(frames, tmp_path / "x.png", n=4)
    strip = iio.imread(png)
    assert strip.shape == (H, 4 * W, 3)
    # evenly spaced frames 0, 2, 4, 6 (first and last included)
    assert [int(strip[0, k * W, 0]) for k in range(4)] == [0, 40, 80, 120]
    assert not list(tmp_path.glob("**/.*.tmp"))
    with pytest.raises(ValueError, match="fps must be > 0"):
        render.save_gif(frames, tmp_path / "y.gif", fps=0)


def _blue_obstacle_pixels(img):
    r, g, b = (img[..., k].astype(int) for k in range(3))
    return int(((b - r > 50) & (b - g > 30)).sum())


@pytest.mark.parametrize("name, g", [("hch", {"d": 3.2, "h": 0.35}), ("hca", {"u": 19.5}), ("hcu", {"h": 0.3})])
def test_render_scene_shows_cheetah_and_obstacle(name, g):
    img = render.render_scene(name, g, width=240, height=135)
    assert img.shape == (135, 240, 3)
    assert _blue_obstacle_pixels(img) > 30  # the obstacle (blue-grey boxes) is in view
    r, gg, b = (img[..., k].astype(int) for k in range(3))
    assert int(((r - b > 60) & (r > 120)).sum()) > 10  # the (tan/pink) cheetah is in view


def test_env_gallery_png(tmp_path):
    levels = {"hch": [{"d": 2.2, "h": 0.3}], "hca": [{"u": 8.0}], "hcu": [{"h": 0.25}, {"h": 0.35}]}
    out = render.env_gallery(levels, tmp_path / "gallery.png", width=W, height=H, dpi=100)
    img = iio.imread(out)
    assert img.shape[:2] == (round(3 * (H / 100 + 0.35) * 100), 2 * W)
    assert img.shape[2] in (3, 4)
    assert _blue_obstacle_pixels(img) > 50
    with pytest.raises(ValueError, match="levels must map"):
        render.env_gallery({}, tmp_path / "none.png")
