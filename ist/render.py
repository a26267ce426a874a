"""Offscreen rendering: GL backend choice, frames, GIFs, PNG strips and the env gallery.

MuJoCo picks its OpenGL backend from ``MUJOCO_GL`` when ``mujoco`` is first imported;
:func:`ist.gl.setup_gl` (re-exported here) picks it, and runs when ``ist.gl`` is imported, which
this module and ``ist.envs`` do at their top. This module itself imports ``mujoco``,
``imageio``, ``matplotlib`` and ``ist.envs`` only inside the functions that need them; the
dependency runs one way (``gl`` <- ``envs`` <- ``render``): ``ist.envs`` never imports this module.

Usage::

    from ist import envs, render
    env = envs.make("hch", d=2.2, h=0.3, render_mode="rgb_array", width=320, height=240)
    frames = render.render_frames(env, policy=None, steps=100, every=2)   # closes env
    render.save_gif(frames, "reports/figures/hch.gif", fps=10)
    render.save_strip(frames, "reports/figures/hch.png", n=5)
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ist import gl
from ist.gl import setup_gl
from ist.io import atomic_path

__all__ = ["setup_gl", "check_rendering", "render_frames", "save_gif", "save_strip", "env_gallery"]

_FIX_HINT = (
    "install libosmesa6 (apt-get install libosmesa6) for CPU rendering, "
    "or set MUJOCO_GL=egl on a GPU machine"
)


_PROBE_XML = """
<mujoco><worldbody><light pos="0 0 2"/><geom type="sphere" size=".1" rgba="1 0 0 1"/>
<camera name="c" pos="0 -1 0" xyaxes="1 0 0 0 0 1"/></worldbody></mujoco>
"""

_PROBE_SRC = (
    "import mujoco, numpy as np\n"
    f"m = mujoco.MjModel.from_xml_string('''{_PROBE_XML}''')\n"
    "d = mujoco.MjData(m); mujoco.mj_forward(m, d)\n"
    "r = mujoco.Renderer(m, 16, 16); r.update_scene(d, camera='c'); img = r.render(); r.close()\n"
    "assert img.shape == (16, 16, 3) and img.max() > 0, 'blank frame'\n"
)


def _probe_here() -> None:
    ns: dict[str, Any] = {}
    exec(_PROBE_SRC, ns)  # noqa: S102 - our own constant source


def _probe_subprocess(backend: str, timeout: float = 60.0) -> str | None:
    """Try ``backend`` in a fresh interpreter; None on success, else the error's last line."""
    env = dict(os.environ, MUJOCO_GL=backend, PYOPENGL_PLATFORM=backend)
    try:
        res = subprocess.run([sys.executable, "-c", _PROBE_SRC], env=env, capture_output=True,
                             text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return "timed out"
    if res.returncode == 0:
        return None
    lines = [ln for ln in (res.stderr or res.stdout).strip().splitlines() if ln.strip()]
    return lines[-1] if lines else f"exit code {res.returncode}"


def check_rendering() -> str:
    """Render a tiny offscreen frame with the current backend; return the backend's name.

    Raises:
        RuntimeError: when the current backend fails. The message lists every backend tried
            (the current one in this process, then EGL and OSMesa in subprocesses, since a
            process cannot switch backends once ``mujoco`` has loaded one) with its error,
            names the one that would work if any, and says how to fix it.
    """
    backend = gl.setup_gl()
    try:
        _probe_here()
        return backend
    except Exception as exc:  # noqa: BLE001 - reported below
        loaded = gl.loaded_backend()
        used = backend if loaded in (None, backend) else f"{loaded or 'glfw'} (mujoco imported before setup_gl)"
        tried = [f"{used} (this process): {type(exc).__name__}: {exc}"]
    working = []
    for other in ("egl", "osmesa"):
        if other == backend:
            continue
        err = _probe_subprocess(other)
        tried.append(f"{other}: {'works' if err is None else err}")
        if err is None:
            working.append(other)
    hint = (f"set MUJOCO_GL={working[0]} before starting Python" if working else _FIX_HINT)
    raise RuntimeError("MuJoCo offscreen rendering failed. Backends tried:\n  "
                       + "\n  ".join(tried) + f"\nFix: {hint}.")


def render_frames(
    env: Any,
    policy: Callable[[np.ndarray], np.ndarray] | None = None,
    steps: int = 200,
    every: int = 1,
    seed: int | None = 0,
    close: bool = True,
) -> list[np.ndarray]:
    """Roll ``env`` out and return RGB frames (``H x W x 3`` uint8) from its tracking camera.

    Args:
        env: a Gymnasium env made with ``render_mode="rgb_array"`` (``ist.envs.make`` gives
            its envs the model's ``track`` camera, which follows the cheetah).
        policy: callable ``obs -> action``; None applies the zero action.
        steps: number of env steps (the rollout stops early when the episode ends).
        every: keep one frame every ``every`` steps (the reset frame is always kept).
        seed: passed to ``env.reset``.
        close: close the env afterwards (OSMesa errors at exit on envs left open).
    """
    if getattr(env, "render_mode", None) != "rgb_array":
        raise ValueError(f"render_frames: env.render_mode must be 'rgb_array', got {env.render_mode!r}")
    if steps < 0:
        raise ValueError(f"render_frames: steps must be >= 0, got {steps}")
    if every < 1:
        raise ValueError(f"render_frames: every must be >= 1, got {every}")
    try:
        obs, _ = env.reset(seed=seed)
        frames = [np.asarray(env.render()).copy()]
        zero = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
        for t in range(1, steps + 1):
            action = zero if policy is None else np.asarray(policy(obs), dtype=env.action_space.dtype)
            obs, _, terminated, truncated, _ = env.step(action)
            if t % every == 0 or terminated or truncated:
                frames.append(np.asarray(env.render()).copy())
            if terminated or truncated:
                break
    finally:
        if close:
            env.close()
    return frames


def _check_frames(frames: Sequence[np.ndarray], who: str) -> np.ndarray:
    if len(frames) == 0:
        raise ValueError(f"{who}: frames must be a non-empty list of H x W x 3 arrays, got 0 frames")
    arr = np.stack([np.asarray(f) for f in frames])
    if arr.ndim != 4 or arr.shape[-1] not in (3, 4):
        raise ValueError(f"{who}: frames must be H x W x 3 (or 4) images, got shape {arr.shape[1:]}")
    return arr.astype(np.uint8, copy=False)


def save_gif(frames: Sequence[np.ndarray], path: str | os.PathLike, fps: float = 20.0) -> Path:
    """Write ``frames`` as a looping GIF at ``fps`` frames per second (atomically)."""
    import imageio.v3 as iio

    if fps <= 0:
        raise ValueError(f"save_gif: fps must be > 0, got {fps}")
    arr = _check_frames(frames, "save_gif")
    return atomic_path(path, lambda tmp: iio.imwrite(tmp, arr, extension=".gif",
                                                       duration=1000.0 / fps, loop=0), ".gif")


def save_strip(frames: Sequence[np.ndarray], path: str | os.PathLike, n: int = 5) -> Path:
    """Write a PNG of ``n`` evenly spaced frames (first and last included) side by side."""
    import imageio.v3 as iio

    arr = _check_frames(frames, "save_strip")
    if n < 1:
        raise ValueError(f"save_strip: n must be >= 1, got {n}")
    idx = np.unique(np.linspace(0, len(arr) - 1, num=min(n, len(arr))).round().astype(int))
    strip = np.concatenate(list(arr[idx]), axis=1)
    return atomic_path(path, lambda tmp: iio.imwrite(tmp, strip, extension=".png"), ".png")


def _side_camera(x_lo: float, x_hi: float, z_mid: float, fovy: float, aspect: float):
    """A free camera on the -y side looking at +y that frames x in [x_lo, x_hi]."""
    import mujoco

    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = (0.5 * (x_lo + x_hi), 0.0, z_mid)
    half_hfov = np.arctan(np.tan(np.deg2rad(fovy) / 2) * aspect)
    cam.distance = 1.08 * 0.5 * (x_hi - x_lo) / np.tan(half_hfov)
    cam.azimuth = 90.0
    cam.elevation = -14.0
    return cam


def render_scene(name: str, geometry: Mapping[str, float], width: int = 480, height: int = 270,
                 seed: int = 0, body: str = "halfcheetah") -> np.ndarray:
    """One offscreen frame of env ``name`` at ``geometry`` on ``body`` just after reset, from a fixed side
    camera that frames the body, the obstacle and (HCH, HCU) the finish line."""
    import mujoco

    from ist import envs

    env = envs.make(name, body=body, **geometry)
    try:
        env.reset(seed=seed)
        base = env.unwrapped
        x_lo, x_hi, z_top = base.scene_extent() if hasattr(base, "scene_extent") else (-1.0, 1.5, 0.0)
        model, data = base.model, base.data
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, height)
        cam = _side_camera(x_lo, x_hi, 0.5 * max(z_top, 0.8), model.vis.global_.fovy, width / height)
        renderer = mujoco.Renderer(model, height, width)
        try:
            renderer.update_scene(data, camera=cam)
            return renderer.render().copy()
        finally:
            renderer.close()
    finally:
        env.close()


def env_gallery(levels: Mapping[str, Sequence[Mapping[str, float]]], path: str | os.PathLike,
                width: int = 480, height: int = 270, dpi: int = 100, body: str = "halfcheetah") -> Path:
    """Save a PNG grid with one frame of each target env at each level.

    Args:
        levels: family name -> list of geometry dicts, e.g. params.yaml's
            ``{"hch": [{"d": 2.2, "h": 0.3}, ...], "hca": [...], "hcu": [...]}``. Rows follow
            the dict's order, columns the list's; each panel is titled with its geometry.
        path: output PNG (written atomically).
        width, height: pixel size of each rendered panel.
        body: the body standing at the start (:mod:`ist.bodies`).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [(name, list(lv)) for name, lv in levels.items()]
    if not rows or not any(lv for _, lv in rows):
        raise ValueError("env_gallery: levels must map env names to non-empty lists of geometries")
    ncols = max(len(lv) for _, lv in rows)
    fig, axes = plt.subplots(len(rows), ncols, figsize=(ncols * width / dpi, len(rows) * (height / dpi + 0.35)),
                             dpi=dpi, squeeze=False)
    for r, (name, lv) in enumerate(rows):
        for c in range(ncols):
            ax = axes[r][c]
            ax.axis("off")
            if c < len(lv):
                ax.imshow(render_scene(name, lv[c], width, height, body=body))
                title = " ".join(f"{k}={v:g}" + ("°" if k == "u" else " m") for k, v in lv[c].items() if k != "layout")
                title += f" {lv[c]['layout']}" if lv[c].get("layout", "ramp") != "ramp" else ""
                ax.set_title(f"{name}: {title}", fontsize=10)
    fig.tight_layout()
    try:
        return atomic_path(path, lambda tmp: fig.savefig(tmp, format="png", dpi=dpi), ".png")
    finally:
        plt.close(fig)


def render_skill_gifs(agent, pre: dict, out_dir: str | os.PathLike, steps: int = 150, every: int = 2,
                      body: str = "halfcheetah") -> list[Path]:
    """One offscreen-rendered GIF per DIAYN skill (deterministic actions) of ``agent`` on ``body``, into
    ``out_dir/skill_<z>.gif``; ``pre``: the body's pretrain params (``n_skills``, ``episode_steps``)."""
    from ist.diayn import SkillEnv
    from ist.source import make_source

    steps = min(steps, pre["episode_steps"])
    paths = []
    for z in range(pre["n_skills"]):
        env = SkillEnv(make_source(steps, body, render_mode="rgb_array", width=320, height=240), pre["n_skills"],
                       skill=z)
        frames = render_frames(env, policy=lambda o: agent.act(o, deterministic=True), steps=steps, every=every)
        paths.append(save_gif(frames, Path(out_dir) / f"skill_{z}.gif", fps=int(20 / every)))
    return paths
