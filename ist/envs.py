"""The source env (HalfCheetah-v5) and the three target envs of the paper (Figure 5), on either body.

Short names: ``hc`` (source), ``hch`` (hurdle), ``hca`` (ascending ramp), ``hcu`` (upstairs)::

    from ist import envs
    env = envs.make("hch", d=2.2, h=0.3)                   # or gymnasium.make("ist/HalfCheetahHurdle-v0", d=2.2, h=0.3)
    envs.validate_geometry("hcu", h=0.7)                   # ValueError: hcu: h must be in (0, 0.6] m, got 0.7

Bodies. ``body`` (:mod:`ist.bodies`; ``make(name, body="walker2d")``) puts the same obstacles around
Walker2d-v5 instead of the cheetah: the same geometry and success lines, each body's own start
height, healthy rule (Walker2d's episode ends when it falls, as its source env's does), velocity
clip and step reward (:class:`ist.bodies.Body`). Everything below is the cheetah's, the default;
Walker2d's ids are ``ist/Walker2dHurdle-v0``, ``ist/Walker2dAscending-v0``, ``ist/Walker2dUpstairs-v0``
(registered cap 1000 steps of 0.008 s). The family names ``hch``, ``hca``, ``hcu`` are the paper's
and name the family on either body.

Models. Every model is generated in code on the cheetah of :mod:`ist.source` (the stock
``half_cheetah.xml`` that Gymnasium ships, its deprecated ``settotalmass="14"`` replaced by the
equivalent geom density; the source env and its model live there so that the DIAYN stage does
not depend on the target envs), and the obstacles are added as world boxes with ``contype="1" conaffinity="1"`` (the stock default class has
``conaffinity="0"``, which would make them ghosts the cheetah runs through). Obstacles span
the track, |y| <= 1 m (the cheetah is planar at y = 0). The generated XML is cached in
``$IST_CACHE_DIR`` (default ``<tmp>/ist-mjcf-<uid>``) under its content hash, written
atomically (temporary file + rename), so concurrent processes are safe.

Geometry (x is along the track, the torso starts at x = 0, z = 0.7 m):

- ``hch`` (d, h): one box hurdle, 0.2 m thick along x, height h, centred at
  ``x_c = 1.0 + 0.5 * (d - 2.2)``: the rule that maps the authors' two settings
  (x_c = 1.0 for d = 2.2, x_c = 1.5 for d = 3.2). Success: torso x > d, not flipped.
  d in [2.2, 20] m (below 2.2 the hurdle would touch the cheetah's start pose; d always lies
  past the far face x_c + 0.1 = 0.5 d), h in (0, 1.0] m.
- ``hca`` (u, degrees): flat floor, a ramp of slope u from its foot at x = 5 m rising to
  2 m (top edge at x = 5 + 2/tan u), then a platform 2 m high and 20 m long. Success: torso
  at least 1 m above its start height, not flipped. The terrain keeps rising well past the
  success height, as the authors' 14 m tilted slab does (it rises to about 3.3 m): a standing
  cheetah's torso sits 0.13 m below its start height, so success means climbing until the
  ground beneath is about 1.13 m high (``ramp_success_x``: 1.13 / tan u past the ramp's foot,
  8.1 m at 8 degrees, 4.6 m at 13.76, 3.2 m at 19.5), not bouncing on a platform exactly
  as high as the success line. The start height is the model's initial torso height
  (0.7 m, before reset noise), so success is ``rootz = qpos[1] >= 1.0``; measuring from the
  noisy reset pose would move the bar by up to +-0.1 m from episode to episode.
  u in (0, 45) degrees.
  ``layout`` (``HCA_LAYOUTS``): ``ramp`` (the default, the geometry above) or ``slab``, the authors'
  model: a 14 m box, 2 m thick, centred at x = 8, z = 0 and rotated about y by pi - radians(u)
  (their ``axisangle 0 1 0 2.8`` at 19.5 degrees), with a box 6 m long and 1 m high under its far
  end at x = 15 (x in [12, 18]). Its upper face leaves the floor at x = 0.93 (8 degrees), 3.80
  (13.76), 5.00 (19.5) and the ground is 1.13 m high at x = 8.87, 8.42, 8.20 (the ramp: 13.06,
  9.62, 8.20; ``hca_foot_x``, ``hca_success_x``); the success rule is the ramp's. The rotation is
  pi - radians(u), so u is the slope in both layouts; the authors' exact models are u =
  degrees(pi - theta) for theta = 3.0, 2.9, 2.8 (8.113, 13.842, 19.572 degrees; Table 1's labels
  are near (pi - theta) x 57: 8.07, 13.77, 19.47), 2.5 cm at most from the labels' points.
  u in [8, 45) degrees: the slab's near end is fixed, so below 8 degrees its upper edge stands
  above the floor as a step (cos u - 7 sin u m: 1.6 cm at 8 degrees, 39 cm at 5). The ramp's
  normalised geometry omits ``layout`` (``{"u": 8.0}``, as before the key existed); the slab's
  keeps it.
- ``hcu`` (h): three steps, 2 m deep, on x in [1,3], [3,5], [5,7], tops at h, 2h, 3h.
  Success: torso x > 6 (on the top step), not flipped. h in (0, 0.6] m.

"Not flipped": torso pitch ``rooty = qpos[2]`` in (-2.85, 3) rad (raw angle, not wrapped:
a full somersault counts as flipped).

Reward of the target envs (the authors' code), a step of 0.05 s:
``dx/dt - 0.1 * ||a||^2 - 1``, plus HCA ``+ rootz``, HCU ``+ rootz - 0.5 * pitch``, where the
"torso height" rootz = qpos[1] is the torso's height above its initial 0.7 m; on success the
bonus (HCH +500, HCA +1500, HCU +1500) is added and the episode ends (``terminated=True``).
Time limit: Gymnasium's ``TimeLimit``, the only one, so ``env.spec.max_episode_steps`` is the
truth: the three ids are registered with ``max_episode_steps=DEFAULT_MAX_STEPS`` (500), which
``make(name, max_steps=N)`` (or ``gymnasium.make(id, max_episode_steps=N)``) changes; the env
itself never truncates. The last step gives ``truncated=True`` (with ``terminated=True`` too if it
succeeds then). ``info["success"]`` is a bool in every step's info and in reset's (False).
``hc`` is HalfCheetah-v5 itself (its reward, never terminates, Gymnasium's registered 1000-step
TimeLimit unless ``max_steps`` is given), on the same generated cheetah model (identical
compiled arrays, no deprecation warning).

Observation of the target envs (float64, 21 floats): the 17 of HalfCheetah-v5
(``qpos[1:]``, ``qvel``), then ``TASK_FEATURES``:

- ``x``: torso x (m);
- ``dx_obstacle``: signed distance from the torso x to the near (-x) edge of the next
  obstacle, the first whose far edge is still ahead of the torso (the last one once all are
  passed); negative once the torso is over or past that edge. HCA's obstacle is the ramp and
  platform together (near edge: the ramp foot at x = 5), or the slab and the box under it
  (near edge: where the slab's face leaves the floor; far edge: the box's end at x = 18);
- ``obstacle_height``: that obstacle's top height (m): h for HCH, 2 for HCA (the slab: its
  highest edge, 7 sin u + cos u), (i+1) h for HCU;
- ``height_above_ground``: torso z minus the terrain height directly below the torso (m).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from typing import Any

from ist import source  # first: it sets up MUJOCO_GL before mujoco is imported
from ist.bodies import BODIES, DEFAULT_BODY, Body, get_body
from ist.source import SOURCE_OBS_DIM
from ist.geometry import (BOUNDS, CHOICES, DEFAULT_GEOMETRY, ENV_NAMES, HCA_LAYOUTS,  # noqa: E402,F401
                          HURDLE_THICKNESS, SLAB_MIN_SLOPE, hurdle_x, validate_geometry)

import gymnasium  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from gymnasium import utils  # noqa: E402
from gymnasium.envs.mujoco.half_cheetah_v5 import HalfCheetahEnv  # noqa: E402
from gymnasium.envs.mujoco.walker2d_v5 import Walker2dEnv  # noqa: E402
from gymnasium.spaces import Box  # noqa: E402

__all__ = [
    "SOURCE_OBS_DIM", "TASK_FEATURES", "TASK_OBS_DIM", "TARGET_OBS_DIM", "ENV_NAMES", "ENV_IDS",
    "DEFAULT_GEOMETRY", "DEFAULT_MAX_STEPS", "SKILL_OBS", "validate_geometry", "make", "model_xml", "hurdle_x",
    "ramp_top_x", "ramp_success_x", "HCA_LAYOUTS", "hca_foot_x", "hca_success_x", "slab_ground_height",
    "skill_observation",
    "HalfCheetahHurdleEnv", "HalfCheetahAscendingEnv", "HalfCheetahUpstairsEnv",
    "Walker2dHurdleEnv", "Walker2dAscendingEnv", "Walker2dUpstairsEnv",
]

TASK_FEATURES = ("x", "dx_obstacle", "obstacle_height", "height_above_ground")
TASK_OBS_DIM = len(TASK_FEATURES)
TARGET_OBS_DIM = SOURCE_OBS_DIM + TASK_OBS_DIM
TORSO_START_Z = BODIES[DEFAULT_BODY].torso_start_z  # the cheetah's torso starts 0.7 m high (qpos[1] = z - 0.7)
SKILL_OBS = ("terrain", "world")  # what the skills see of the torso height: see skill_observation
ENV_IDS = {"hc": BODIES[DEFAULT_BODY].source_id, **BODIES[DEFAULT_BODY].target_ids}  # the cheetah's
_MAKE_KEYWORDS = ("max_steps", "render_mode", "width", "height")
DEFAULT_MAX_STEPS = BODIES[DEFAULT_BODY].target_max_steps  # the cheetah's targets' cap, 500 (the authors'; PSS 1000)

PITCH_RANGE = BODIES[DEFAULT_BODY].pitch_range  # the cheetah's "not flipped"
SUCCESS_BONUS = {"hch": 500.0, "hca": 1500.0, "hcu": 1500.0}
RAMP_FOOT_X = 5.0
RAMP_TOP_HEIGHT = 2.0  # the ramp rises this high, then a platform: well above the success line at every slope
HCA_SUCCESS_RISE = 1.0  # success: torso this far above its start height (the authors' qpos[1] > 1)
STANDING_DROP = BODIES[DEFAULT_BODY].standing_drop  # a standing cheetah's torso settles this far below its start
RAMP_SUCCESS_GROUND = HCA_SUCCESS_RISE + STANDING_DROP  # ground height where a standing cheetah's torso succeeds
PLATFORM_LENGTH = 20.0
# the authors' HCA model (layout slab): the slab's centre, half length along the slope and half thickness, and
# the box under its far end (centre x, half length, height; it stands on the floor)
SLAB_CENTRE_X, SLAB_HALF_LENGTH, SLAB_HALF_THICKNESS = 8.0, 7.0, 1.0
SLAB_BOX_X, SLAB_BOX_HALF_LENGTH, SLAB_BOX_HEIGHT = 15.0, 3.0, 1.0
STEP_DEPTH = 2.0
STEPS_START_X = 1.0
HCU_SUCCESS_X = 6.0
TRACK_HALF_WIDTH = 1.0
_OBSTACLE_RGBA = "0.45 0.5 0.75 1"
_FINISH_RGBA = "0.9 0.15 0.15 0.35"


# --------------------------------------------------------------------------- geometry
def ramp_top_x(u: float) -> float:
    """x where HCA's ramp of slope ``u`` degrees meets the platform at ``RAMP_TOP_HEIGHT`` (2 m)."""
    return RAMP_FOOT_X + RAMP_TOP_HEIGHT / math.tan(math.radians(u))


def success_ground(body: str = DEFAULT_BODY) -> float:
    """Ground height (m) where ``body``'s standing torso is 1 m above its start: 1.13 (cheetah), 1.04 (Walker2d)."""
    return HCA_SUCCESS_RISE + get_body(body).standing_drop


def ramp_success_x(u: float, body: str = DEFAULT_BODY) -> float:
    """x on HCA's ramp where a standing torso is 1 m above its start (the cheetah's: ground 1.13 m high)."""
    return RAMP_FOOT_X + success_ground(body) / math.tan(math.radians(u))


def _slab_corners(u: float) -> list[tuple[float, float]]:
    """(x, z) of the slab's section at slope ``u`` degrees: near upper, far upper, far lower, near lower corner."""
    a = math.radians(u)
    tx, tz, nx, nz = math.cos(a), math.sin(a), -math.sin(a), math.cos(a)  # along the face, and its upward normal
    L, T = SLAB_HALF_LENGTH, SLAB_HALF_THICKNESS
    return [(SLAB_CENTRE_X + sl * L * tx + st * T * nx, sl * L * tz + st * T * nz)
            for sl, st in ((-1, 1), (1, 1), (1, -1), (-1, -1))]


def _slab_top(u: float) -> float:
    """Height of the slab's highest edge (its far upper corner): 7 sin u + cos u."""
    return _slab_corners(u)[1][1]


def slab_ground_height(x: float, u: float) -> float:
    """Terrain height at ``x`` on the authors' slab at slope ``u`` degrees: the highest of the floor,
    the slab's section and the box under its far end."""
    top = 0.0
    if abs(x - SLAB_BOX_X) <= SLAB_BOX_HALF_LENGTH:
        top = SLAB_BOX_HEIGHT
    corners = _slab_corners(u)
    for (x0, z0), (x1, z1) in zip(corners, corners[1:] + corners[:1], strict=True):
        # the section is convex: its top at x is the highest of the edges that span x
        if min(x0, x1) <= x <= max(x0, x1) and x0 != x1:
            top = max(top, z0 + (x - x0) * (z1 - z0) / (x1 - x0))
    return top


def _slab_face_x(u: float, z: float) -> float:
    """x where the slab's upper face (the line through its near and far upper corners) is ``z`` high."""
    (x0, z0), _ = _slab_corners(u)[:2]
    return x0 + (z - z0) / math.tan(math.radians(u))


def hca_foot_x(u: float, layout: str = "ramp") -> float:
    """x where HCA's climbing surface leaves the floor: the ramp's foot (5 m), or where the slab's upper
    face meets the floor (its near upper corner where that stands above the floor, below 8.13 degrees)."""
    if layout == "ramp":
        return RAMP_FOOT_X
    _check_layout(layout)
    (x0, z0), _ = _slab_corners(u)[:2]
    return x0 if z0 >= 0.0 else _slab_face_x(u, 0.0)


def hca_success_x(u: float, layout: str = "ramp", body: str = DEFAULT_BODY) -> float:
    """x on HCA where a standing torso is 1 m above its start (success): the cheetah's ground 1.13 m high."""
    if layout == "ramp":
        return ramp_success_x(u, body)
    _check_layout(layout)
    return _slab_face_x(u, success_ground(body))


def _check_layout(layout: str) -> None:
    if layout not in HCA_LAYOUTS:
        raise ValueError(f"hca: layout must be one of {', '.join(HCA_LAYOUTS)}, got {layout!r}")


def _obstacles(name: str, g: dict[str, Any]) -> list[tuple[float, float, float]]:
    """(near x, far x, top height) of each obstacle, in track order."""
    if name == "hch":
        xc = hurdle_x(g["d"])
        return [(xc - HURDLE_THICKNESS / 2, xc + HURDLE_THICKNESS / 2, g["h"])]
    if name == "hca" and g.get("layout") == "slab":
        far = max(SLAB_BOX_X + SLAB_BOX_HALF_LENGTH, max(x for x, _ in _slab_corners(g["u"])))
        return [(hca_foot_x(g["u"], "slab"), far, _slab_top(g["u"]))]
    if name == "hca":
        return [(RAMP_FOOT_X, ramp_top_x(g["u"]) + PLATFORM_LENGTH, RAMP_TOP_HEIGHT)]
    if name == "hcu":
        return [(STEPS_START_X + STEP_DEPTH * i, STEPS_START_X + STEP_DEPTH * (i + 1), (i + 1) * g["h"])
                for i in range(3)]
    return []


# --------------------------------------------------------------------------- MJCF
def _f(*xs: float) -> str:
    return " ".join(repr(float(x)) for x in xs)


def _box(parent: ET.Element, name: str, pos: tuple[float, float, float], size: tuple[float, float, float],
         quat: tuple[float, float, float, float] | None = None) -> None:
    attrs = {"name": name, "type": "box", "pos": _f(*pos), "size": _f(*size), "contype": "1",
             "conaffinity": "1", "condim": "3", "rgba": _OBSTACLE_RGBA}
    if quat is not None:
        attrs["quat"] = _f(*quat)
    ET.SubElement(parent, "geom", attrs)


def _finish_site(parent: ET.Element, x: float, z: float = 0.0) -> None:
    """A translucent, visual-only marker of the finish line standing on height ``z`` (sites never collide)."""
    ET.SubElement(parent, "site", {"name": "finish", "type": "box", "pos": _f(x, 0, z + 0.75),
                                   "size": _f(0.01, TRACK_HALF_WIDTH, 0.75), "rgba": _FINISH_RGBA})


def model_xml(name: str, body: str = DEFAULT_BODY, **geometry: Any) -> str:
    """The MJCF text of env ``name`` at ``geometry`` on ``body`` (``hc``: the plain body of :mod:`ist.source`)."""
    g = validate_geometry(name, **geometry)
    if name == "hc":
        return source.body_xml(body, "hc")
    return source.body_xml(body, name, lambda world: _add_obstacles(world, name, g, body))


def _add_obstacles(world: ET.Element, name: str, g: dict[str, Any], body: str = DEFAULT_BODY) -> None:
    w = TRACK_HALF_WIDTH
    if name == "hch":
        (x0, x1, h), = _obstacles(name, g)
        _box(world, "hurdle", (0.5 * (x0 + x1), 0.0, h / 2), (HURDLE_THICKNESS / 2, w, h / 2))
        _finish_site(world, g["d"])
    elif name == "hca" and g.get("layout") == "slab":
        theta = math.pi - math.radians(g["u"])  # the authors' axisangle 0 1 0 theta (2.8 at 19.5 degrees)
        quat = (math.cos(theta / 2), 0.0, math.sin(theta / 2), 0.0)
        _box(world, "slab", (SLAB_CENTRE_X, 0.0, 0.0), (SLAB_HALF_LENGTH, w, SLAB_HALF_THICKNESS), quat)
        _box(world, "slab_box", (SLAB_BOX_X, 0.0, SLAB_BOX_HEIGHT / 2),
             (SLAB_BOX_HALF_LENGTH, w, SLAB_BOX_HEIGHT / 2))
        _finish_site(world, hca_success_x(g["u"], "slab", body), success_ground(body))
    elif name == "hca":
        u = math.radians(g["u"])
        length = RAMP_TOP_HEIGHT / math.sin(u)  # along the slope, foot to top edge
        extra, half_t = 0.5, 0.25  # ramp continues 0.5 m below the floor; 0.5 m thick
        tx, tz, nx, nz = math.cos(u), math.sin(u), -math.sin(u), math.cos(u)
        s_mid = 0.5 * (length - extra)
        centre = (RAMP_FOOT_X + s_mid * tx - half_t * nx, 0.0, s_mid * tz - half_t * nz)
        quat = (math.cos(-u / 2), 0.0, math.sin(-u / 2), 0.0)  # rotate -u about y: box x -> (cos u, sin u)
        _box(world, "ramp", centre, (0.5 * (length + extra), w, half_t), quat)
        x_top = ramp_top_x(g["u"])
        _box(world, "platform", (x_top + PLATFORM_LENGTH / 2, 0.0, RAMP_TOP_HEIGHT / 2),
             (PLATFORM_LENGTH / 2, w, RAMP_TOP_HEIGHT / 2))
        _finish_site(world, ramp_success_x(g["u"], body), success_ground(body))  # where a standing torso succeeds
    elif name == "hcu":
        for i, (x0, x1, top) in enumerate(_obstacles(name, g)):
            _box(world, f"step{i}", (0.5 * (x0 + x1), 0.0, top / 2), (0.5 * (x1 - x0), w, top / 2))
        _finish_site(world, HCU_SUCCESS_X)


def model_path(name: str, body: str = DEFAULT_BODY, **geometry: Any) -> str:
    """Path of the cached MJCF file of env ``name`` at ``geometry`` on ``body`` (written atomically once)."""
    return source.cached_model_path(source.model_stem(body, name), model_xml(name, body, **geometry))



# --------------------------------------------------------------------------- skills' view
def skill_observation(obs: np.ndarray, mode: str = "terrain", body: str = DEFAULT_BODY) -> np.ndarray:
    """The source observation (17 floats) a skill sees on a target env's observation ``obs``.

    ``world``: the first 17 floats as they are (the authors'): ``obs[0] = qpos[1]``, the torso's
    height above its start in world terms, which climbs by up to 1 m on HCA's ramp and HCU's
    stairs, far outside any state of the flat ground the skills learned on. ``terrain``: the
    same, with ``obs[0]`` the torso's height above the ground beneath it, minus the start height
    (``height_above_ground - 0.7``), which on flat ground is exactly ``qpos[1]``: the skills see the
    ground they stand on the way they knew it. On Walker2d, whose ``qpos[1]`` is the height itself,
    ``obs[0]`` is ``height_above_ground``. Works on one observation or a batch (last axis).
    """
    if mode not in SKILL_OBS:
        raise ValueError(f"transfer.skill_obs must be one of {', '.join(SKILL_OBS)}, got {mode!r}")
    obs = np.asarray(obs)
    out = np.array(obs[..., :SOURCE_OBS_DIM], dtype=np.float64)
    if mode == "terrain":
        out[..., 0] = get_body(body).flat_rootz(obs[..., SOURCE_OBS_DIM + TASK_FEATURES.index("height_above_ground")])
    return out


# --------------------------------------------------------------------------- envs
class _TargetEnv:
    """A body's Gymnasium env on a generated track with one family of obstacles (see the module doc).

    A mixin: each concrete env is ``(family task, body's Gymnasium env)``, e.g.
    ``HalfCheetahHurdleEnv(_Hurdle, HalfCheetahEnv)``; ``body`` is its :class:`ist.bodies.Body`.
    """

    family: str = ""
    body: Body = BODIES[DEFAULT_BODY]

    def __init__(self, geometry: dict[str, Any], max_steps: int | None = None, **kwargs: Any):
        env_id = self.body.target_ids[self.family]
        if max_steps is not None:
            # gymnasium.make adds the registered TimeLimit after building the env, out of its reach:
            # a limit of the env's own would disagree with env.spec.max_episode_steps.
            raise ValueError(
                f"{self.family}: the time limit is Gymnasium's TimeLimit (env.spec.max_episode_steps, default "
                f"{self.body.target_max_steps}): use ist.envs.make({self.family!r}, max_steps={max_steps!r}) or "
                f"gymnasium.make({env_id!r}, max_episode_steps={max_steps!r})")
        self.geometry = validate_geometry(self.family, **geometry)
        self._obstacle_list = _obstacles(self.family, self.geometry)
        self._bonus = SUCCESS_BONUS[self.family]
        if "xml_file" in kwargs:
            raise ValueError(f"{self.family}: xml_file is generated from the geometry; do not pass it")
        if kwargs.get("camera_name") is None and kwargs.get("camera_id") is None:
            kwargs["camera_name"] = "track"  # the model's camera that follows the body
        super().__init__(xml_file=model_path(self.family, self.body.name, **self.geometry), **kwargs)
        utils.EzPickle.__init__(self, **self.geometry, **kwargs)
        self.observation_space = Box(low=-np.inf, high=np.inf, shape=(TARGET_OBS_DIM,), dtype=np.float64)
        self.observation_structure = {**self.observation_structure, "task": TASK_OBS_DIM}
        torso = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, "torso")
        self._torso_z0 = float(self.model.body_pos[torso][2])
        assert self._torso_z0 == self.body.torso_start_z, f"the stock {self.body.label}'s torso start height"

    # terrain ----------------------------------------------------------------
    def ground_height(self, x: float) -> float:
        """Terrain height (m) at track position ``x``."""
        for x0, x1, top in self._obstacle_list:
            if x0 <= x <= x1:
                return top
        return 0.0

    def scene_extent(self) -> tuple[float, float, float]:
        """(x_lo, x_hi, z_top) a camera should frame to show the body and the task."""
        raise NotImplementedError

    def _task_features(self) -> tuple[float, float, float, float]:
        x = float(self.data.qpos[0])
        nxt = self._obstacle_list[-1]
        for ob in self._obstacle_list:
            if x < ob[1]:
                nxt = ob
                break
        z = self.body.torso_z(float(self.data.qpos[1]))
        return x, nxt[0] - x, nxt[2], z - self.ground_height(x)

    def _get_obs(self) -> np.ndarray:
        qpos, qvel = self.data.qpos, self.data.qvel
        if self.body.qvel_clip is not None:  # as the body's source env observes it
            qvel = np.clip(qvel, -self.body.qvel_clip, self.body.qvel_clip)
        return np.concatenate((qpos[1:], qvel, self._task_features()))

    # task -------------------------------------------------------------------
    def _not_flipped(self) -> bool:
        """The body's healthy rule (:meth:`ist.bodies.Body.healthy`): the cheetah's "not flipped"."""
        def height() -> float:
            return self.body.torso_z(float(self.data.qpos[1])) - self.ground_height(float(self.data.qpos[0]))

        return self.body.healthy(float(self.data.qpos[2]), height)

    def _reached(self) -> bool:
        raise NotImplementedError

    def _shaping(self) -> float:
        return 0.0

    def step(self, action: np.ndarray):
        x_before = float(self.data.qpos[0])
        self.do_simulation(action, self.frame_skip)
        x_after = float(self.data.qpos[0])
        x_velocity = (x_after - x_before) / self.dt
        ctrl_cost = self.control_cost(action)
        shaping = self._shaping()
        healthy = self._not_flipped()
        success = bool(self._reached() and healthy)
        # Walker2d's healthy reward is paid while it stands (its source env's rule); the cheetah's -1 every step
        step_reward = self.body.step_reward if healthy or not self.body.terminate_unhealthy else 0.0
        reward = x_velocity - ctrl_cost + step_reward + shaping + (self._bonus if success else 0.0)
        terminated = success or (self.body.terminate_unhealthy and not healthy)
        truncated = False  # the registered TimeLimit truncates (see the module doc)
        info = {"x_position": x_after, "x_velocity": x_velocity, "reward_forward": x_velocity,
                "reward_ctrl": -ctrl_cost, "reward_shaping": shaping, "success": success}
        if self.body.terminate_unhealthy:
            info["healthy"] = healthy
        if self.render_mode == "human":
            self.render()
        return self._get_obs(), float(reward), bool(terminated), truncated, info

    def _get_reset_info(self) -> dict[str, Any]:
        return {"x_position": float(self.data.qpos[0]), "success": False}


class _Hurdle(_TargetEnv):
    """HCH: one hurdle of height ``h`` m; success when the torso passes x > ``d`` m, healthy."""

    family = "hch"

    def __init__(self, d: float = 2.2, h: float = 0.3, max_steps: int | None = None, **kwargs: Any):
        super().__init__({"d": d, "h": h}, max_steps=max_steps, **kwargs)
        self._d = self.geometry["d"]

    def _reached(self) -> bool:
        return float(self.data.qpos[0]) > self._d

    def scene_extent(self) -> tuple[float, float, float]:
        return -1.2, self._d + 0.6, self.geometry["h"]


class _Ascending(_TargetEnv):
    """HCA: a ramp of slope ``u`` degrees rising to 2 m (``layout="slab"``: the authors' 14 m slab at that
    slope); success when the torso is 1 m above its start."""

    family = "hca"

    def __init__(self, u: float = 8.0, max_steps: int | None = None, layout: str = "ramp", **kwargs: Any):
        super().__init__({"u": u, "layout": layout}, max_steps=max_steps, **kwargs)
        self.layout = self.geometry.get("layout", HCA_LAYOUTS[0])
        self._tan_u = math.tan(math.radians(self.geometry["u"]))
        self._x_top = ramp_top_x(self.geometry["u"])

    def ground_height(self, x: float) -> float:
        if self.layout == "slab":
            return slab_ground_height(x, self.geometry["u"])
        if x < RAMP_FOOT_X:
            return 0.0
        if x < self._x_top:
            return (x - RAMP_FOOT_X) * self._tan_u
        return RAMP_TOP_HEIGHT if x <= self._x_top + PLATFORM_LENGTH else 0.0

    def _reached(self) -> bool:
        return self.body.rise(float(self.data.qpos[1])) >= HCA_SUCCESS_RISE  # torso 1 m above its initial height

    def _shaping(self) -> float:
        return self.body.rise(float(self.data.qpos[1]))

    def scene_extent(self) -> tuple[float, float, float]:
        # the foot of the ramp and the climb up to just past the success line
        return (-1.2, hca_success_x(self.geometry["u"], self.layout, self.body.name) + 1.5,
                success_ground(self.body.name) + 0.3)


class _Upstairs(_TargetEnv):
    """HCU: three 2 m steps of rise ``h`` m on x in [1, 7]; success when the torso passes x > 6."""

    family = "hcu"

    def __init__(self, h: float = 0.25, max_steps: int | None = None, **kwargs: Any):
        super().__init__({"h": h}, max_steps=max_steps, **kwargs)

    def _reached(self) -> bool:
        return float(self.data.qpos[0]) > HCU_SUCCESS_X

    def _shaping(self) -> float:
        return self.body.rise(float(self.data.qpos[1])) - 0.5 * float(self.data.qpos[2])

    def scene_extent(self) -> tuple[float, float, float]:
        return -1.2, 7.6, 3 * self.geometry["h"]


class HalfCheetahHurdleEnv(_Hurdle, HalfCheetahEnv):
    """HCH on HalfCheetah: one hurdle of height ``h`` m; success when the torso passes x > ``d`` m, not flipped."""


class HalfCheetahAscendingEnv(_Ascending, HalfCheetahEnv):
    """HCA on HalfCheetah: success when the torso is 1 m above its start (``qpos[1] >= 1``)."""


class HalfCheetahUpstairsEnv(_Upstairs, HalfCheetahEnv):
    """HCU on HalfCheetah: three steps of rise ``h``; success when the torso passes x > 6."""


class Walker2dHurdleEnv(_Hurdle, Walker2dEnv):
    """HCH on Walker2d: success when the torso passes x > ``d`` m, healthy; the episode ends when it falls."""

    body = BODIES["walker2d"]


class Walker2dAscendingEnv(_Ascending, Walker2dEnv):
    """HCA on Walker2d: success when the torso is 1 m above its start (``qpos[1] >= 2.25``)."""

    body = BODIES["walker2d"]


class Walker2dUpstairsEnv(_Upstairs, Walker2dEnv):
    """HCU on Walker2d: success when the torso passes x > 6, healthy; the episode ends when it falls."""

    body = BODIES["walker2d"]


_CLASSES = {
    "halfcheetah": {"hch": HalfCheetahHurdleEnv, "hca": HalfCheetahAscendingEnv, "hcu": HalfCheetahUpstairsEnv},
    "walker2d": {"hch": Walker2dHurdleEnv, "hca": Walker2dAscendingEnv, "hcu": Walker2dUpstairsEnv},
}

for _body, _classes in _CLASSES.items():
    for _name, _cls in _classes.items():
        _id = BODIES[_body].target_ids[_name]
        if _id not in gymnasium.registry:
            gymnasium.register(id=_id, entry_point=f"{__name__}:{_cls.__name__}",
                               max_episode_steps=BODIES[_body].target_max_steps)


def make(name: str, body: str = DEFAULT_BODY, **kwargs: Any) -> gymnasium.Env:
    """Build env ``name`` (one of ``ENV_NAMES``) on ``body`` (:mod:`ist.bodies`) through ``gymnasium.make``.

    Keywords: the geometry (hch: d, h; hca: u, layout; hcu: h; hc: none) and ``max_steps``,
    ``render_mode``, ``width``, ``height``. Target envs render from the model's tracking
    camera. ``hc`` is HalfCheetah-v5 on the generated (identical, warning-free) cheetah model.
    ``max_steps`` (default: the registered cap, 500 for the cheetah's targets, 1000 for Walker2d's and for ``hc``) is the
    episode's one time limit, Gymnasium's TimeLimit, so ``env.spec.max_episode_steps`` equals it.

    Raises:
        ValueError: unknown name or keyword, or bad geometry (see :func:`validate_geometry`).
    """
    if name not in ENV_NAMES:
        raise ValueError(f"env name must be one of {list(ENV_NAMES)}, got {name!r}")
    b = get_body(body)
    allowed = set(BOUNDS.get(name, {})) | set(CHOICES.get(name, {})) | set(_MAKE_KEYWORDS)
    unknown = sorted(set(kwargs) - allowed)
    if unknown:
        raise ValueError(f"{name}: unknown keyword(s) {unknown}; allowed: {sorted(allowed)}")
    extra = {k: kwargs.pop(k) for k in _MAKE_KEYWORDS if k in kwargs}
    geometry = validate_geometry(name, **kwargs)
    max_steps = extra.pop("max_steps", None)
    if max_steps is not None and (isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer))
                                  or max_steps < 1):
        raise ValueError(f"{name}: max_steps must be a positive integer, got {max_steps!r}")
    # max_steps is the registered TimeLimit's max_episode_steps: the one limit, which env.spec reports
    if name == "hc":
        return source.make_source(max_steps, body, **extra)
    return gymnasium.make(b.target_ids[name], max_episode_steps=b.target_max_steps if max_steps is None
                          else int(max_steps), **geometry, **extra)
