"""The bodies the pipeline runs on: one record a body holds what the code takes for granted about it.

Pure Python (no MuJoCo), so that the params check (:mod:`ist.params`) can use it before any env is
built. ``body`` (top level in params.yaml, default ``halfcheetah``) picks the record; the source env
(:mod:`ist.source`), the target envs (:mod:`ist.envs`), DIAYN (:mod:`ist.diayn`) and the stages read
it from here and nowhere else::

    from ist.bodies import BODIES, get_body
    walker = get_body("walker2d")
    walker.torso_z(1.21)          # 1.21: Walker2d's rootz is the torso's height itself
    BODIES["halfcheetah"].torso_z(-0.13)  # 0.57: HalfCheetah's rootz is relative to its 0.7 m start

Both bodies observe 17 floats (``qpos[1:]`` then ``qvel``) and act with 6, so no shape tells them
apart: every checkpoint and run records its body's name, and :func:`check_body` refuses a mismatch
by name. A record written before bodies existed names none and is the cheetah's.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

SOURCE_OBS_DIM = 17  # both bodies: qpos[1:] (8: rootz, rooty, six joint angles) and qvel (9)
DEFAULT_BODY = "halfcheetah"


@dataclass(frozen=True)
class Body:
    """What one body is, for every stage.

    Attributes:
        name: the value of ``body`` in params.yaml.
        label: the name figures and tables print.
        source_id: the Gymnasium id of the source env, built on the generated model.
        stock_xml: the model file Gymnasium ships (``gymnasium/envs/mujoco/assets``).
        model_prefix: generated models are named ``<prefix>-<env name>``.
        torso_start_z: the torso's height in the model's initial pose (m).
        rootz_relative: whether ``qpos[1]`` is the torso's height above ``torso_start_z`` (HalfCheetah's
            ``rootz`` slide starts at 0) or the height itself (Walker2d's ``rootz`` has ``ref`` 1.25).
        standing_drop: how far below its start a torso settles when the body stands on flat ground (m),
            measured (tests/test_bodies.py): where on a ramp a standing torso reaches HCA's success height.
        pitch_range: healthy torso pitch ``qpos[2]`` (rad), open interval: HalfCheetah's "not flipped"
            (the authors' rule), Walker2d-v5's ``healthy_angle_range``.
        healthy_height: healthy torso height above the ground beneath it (m), open interval, or None:
            Walker2d-v5's ``healthy_z_range`` measured from the terrain (on flat ground, its own rule).
        terminate_unhealthy: whether an unhealthy state ends the episode (Walker2d-v5: it fell).
        source_max_steps: the source env's registered episode cap.
        target_max_steps: the target envs' registered episode cap (a step is ``dt`` seconds).
        dt: seconds a step (frame skip x timestep).
        step_reward: the constant of every target-env step: -1 on the cheetah (the authors', which
            never ends an episode early), +1 on Walker2d (its healthy reward: a body that falls ends its
            episode, so a per-step cost would pay it to fall).
        qvel_clip: the observation clips velocities to +- this (Walker2d-v5: 10), or None.
        skills_dir: where its pretrained DIAYN skills live (git-tracked, shipped).
        pretrain_group: the params group its DIAYN trains with.
        pretrain_stage: the stage that trains them (its name keys its checkpoint and labels its progress; a
            missing skill set asks for ``dvc repro`` of it).
        diayn_reports: where that stage writes its metrics, training log and milestones.
        target_ids: the Gymnasium ids of its target families.
        authors_skills: whether ``pretrain.source: authors`` (the authors' published skills) applies.
    """

    name: str
    label: str
    source_id: str
    stock_xml: str
    model_prefix: str
    torso_start_z: float
    rootz_relative: bool
    standing_drop: float
    pitch_range: tuple[float, float]
    healthy_height: tuple[float, float] | None
    terminate_unhealthy: bool
    source_max_steps: int
    target_max_steps: int
    dt: float
    step_reward: float
    qvel_clip: float | None
    skills_dir: str
    pretrain_group: str
    pretrain_stage: str
    diayn_reports: dict[str, str] = field(default_factory=dict)
    target_ids: dict[str, str] = field(default_factory=dict)
    authors_skills: bool = False

    def torso_z(self, rootz: float) -> float:
        """The torso's height (m) from ``qpos[1]``."""
        return rootz + self.torso_start_z if self.rootz_relative else rootz

    def rise(self, rootz: float) -> float:
        """The torso's height above its start (m) from ``qpos[1]``: HCA's success and shaping measure."""
        return rootz if self.rootz_relative else rootz - self.torso_start_z  # rootz itself: no rounding

    def flat_rootz(self, height_above_ground: float) -> float:
        """The ``qpos[1]`` the body would read at this torso height above flat ground (the skills' terrain view)."""
        return height_above_ground - self.torso_start_z if self.rootz_relative else height_above_ground

    def healthy(self, pitch: float, height_above_ground: Callable[[], float]) -> bool:
        """The body's own healthy rule: pitch within ``pitch_range`` and, where it has one, height within
        ``healthy_height`` above the ground beneath the torso (``height_above_ground()``, asked for only then:
        the cheetah's rule never looks up the terrain)."""
        lo, hi = self.pitch_range
        if not lo < pitch < hi:
            return False
        if self.healthy_height is None:
            return True
        lo, hi = self.healthy_height
        return lo < height_above_ground() < hi


BODIES: dict[str, Body] = {
    "halfcheetah": Body(
        name="halfcheetah", label="HalfCheetah", source_id="HalfCheetah-v5", stock_xml="half_cheetah.xml",
        model_prefix="cheetah", torso_start_z=0.7, rootz_relative=True, standing_drop=0.132,
        pitch_range=(-2.85, 3.0), healthy_height=None, terminate_unhealthy=False,
        source_max_steps=1000, target_max_steps=500, dt=0.05, step_reward=-1.0, qvel_clip=None,
        skills_dir="data/diayn", pretrain_group="pretrain", pretrain_stage="pretrain_diayn",
        diayn_reports={"metrics": "reports/diayn.json", "log": "reports/plots/diayn.tsv",
                       "milestones": "reports/diayn_length.tsv"},
        target_ids={"hch": "ist/HalfCheetahHurdle-v0", "hca": "ist/HalfCheetahAscending-v0",
                    "hcu": "ist/HalfCheetahUpstairs-v0"},
        authors_skills=True),
    "walker2d": Body(
        name="walker2d", label="Walker2d", source_id="Walker2d-v5", stock_xml="walker2d_v5.xml",
        model_prefix="walker", torso_start_z=1.25, rootz_relative=False, standing_drop=0.043,
        pitch_range=(-1.0, 1.0), healthy_height=(0.8, 2.0), terminate_unhealthy=True,
        source_max_steps=1000, target_max_steps=1000, dt=0.008, step_reward=1.0, qvel_clip=10.0,
        skills_dir="data/diayn_walker2d", pretrain_group="pretrain_walker2d",
        pretrain_stage="pretrain_diayn_walker2d",
        diayn_reports={"metrics": "reports/study/walker2d/diayn.json", "log": "reports/study/walker2d/diayn.tsv",
                       "milestones": "reports/study/walker2d/diayn_length.tsv"},
        target_ids={"hch": "ist/Walker2dHurdle-v0", "hca": "ist/Walker2dAscending-v0",
                    "hcu": "ist/Walker2dUpstairs-v0"}),
}
BODY_NAMES = tuple(BODIES)


def get_body(name: str) -> Body:
    """The record of body ``name``; a ValueError naming ``body`` and the allowed values otherwise."""
    if name not in BODIES:
        raise ValueError(f"body must be one of {', '.join(BODY_NAMES)}, got {name!r}")
    return BODIES[name]


def body_record(body: str) -> dict[str, str]:
    """What a record adds to name its body: nothing for the cheetah (as before bodies existed), else ``body``."""
    return {} if body == DEFAULT_BODY else {"body": body}


def recorded_body(record: dict) -> str | None:
    """The body a record (a dict, or an npz's arrays as ist.io.load_npz gives them) names, None where it names
    none (the cheetah's)."""
    got = record.get("body")
    return None if got is None else str(got)


def body_of(params: dict) -> Body:
    """The body that (validated) ``params`` name; a file from before bodies names the cheetah."""
    return BODIES[params.get("body", DEFAULT_BODY)]


def pretrain_of(params: dict) -> dict:
    """The DIAYN params group of the body ``params`` name (``pretrain``, ``pretrain_walker2d``)."""
    return params[body_of(params).pretrain_group]


class BodyMismatch(ValueError):
    """A checkpoint, skill set or run of one body read for another."""


def check_body(recorded: str | None, expected: str, what: str) -> None:
    """Refuse ``what`` (a file or run) recorded on another body than ``expected``, by name.

    ``recorded`` None (a record from before bodies existed) is the cheetah's.
    """
    got = DEFAULT_BODY if recorded is None else recorded
    if got != expected:
        raise BodyMismatch(f"{what} was made on body {got}, not {expected}: set body: {got} in params.yaml, or "
                           f"remake it on {expected}")
