"""The source env ``hc``: HalfCheetah-v5 on the generated, warning-free cheetah model.

This module holds only what the source env needs, so that the DIAYN stage (which trains on
``hc`` alone) depends on it and not on the target envs of :mod:`ist.envs`: editing an
obstacle never retrains the pretrained skills. :mod:`ist.envs` builds the target models on
:func:`cheetah_xml` and re-exports :data:`SOURCE_OBS_DIM` and ``make("hc")``.

The stock ``half_cheetah.xml`` that Gymnasium ships has a deprecated ``settotalmass="14"``
(MuJoCo 4 warns); it is replaced by the equivalent geom density, so the compiled cheetah has
the same masses and inertias as HalfCheetah-v5's (tested on the compiled arrays). Generated XML
is cached in ``$IST_CACHE_DIR`` (default ``<tmp>/ist-mjcf-<uid>``) under its content hash,
written atomically (temporary file + rename), so concurrent processes are safe.
"""

from __future__ import annotations

import functools
import hashlib
import os
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any, Callable

from ist.gl import setup_gl  # not ist.render: render imports envs, never the other way

setup_gl()  # before mujoco is first imported

import gymnasium  # noqa: E402
import mujoco  # noqa: E402

SOURCE_OBS_DIM = 17  # HalfCheetah-v5's observation: qpos[1:] (8) and qvel (9)
SOURCE_ID = "HalfCheetah-v5"
HC_MAX_STEPS = 1000  # HalfCheetah-v5's registered cap


def stock_xml_path() -> Path:
    """Gymnasium's stock ``half_cheetah.xml``."""
    return Path(gymnasium.__file__).parent / "envs" / "mujoco" / "assets" / "half_cheetah.xml"


@functools.lru_cache(maxsize=1)
def cheetah_density() -> float:
    """Geom density that gives the stock total mass (14 kg) without ``settotalmass``."""
    root = ET.parse(stock_xml_path()).getroot()
    compiler = root.find("compiler")
    total = float(compiler.attrib.pop("settotalmass"))
    model = mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))
    default_density = 1000.0  # MuJoCo's default geom density
    return default_density * total / float(model.body_mass.sum())


def cheetah_xml(name: str, add_world: Callable[[ET.Element], None] | None = None) -> str:
    """MJCF text of the cheetah, model name ``cheetah-<name>``; ``add_world(worldbody)`` adds obstacles.

    Whatever ``add_world`` adds lands after the floor and before the cheetah's body.
    """
    root = ET.parse(stock_xml_path()).getroot()
    root.set("model", f"cheetah-{name}")
    root.find("compiler").attrib.pop("settotalmass", None)
    root.find("default").find("geom").set("density", repr(cheetah_density()))  # replaces settotalmass
    world = root.find("worldbody")
    if add_world is not None:
        add_world(world)
    # obstacles right after the floor, before the cheetah's body
    torso = world.find("body")
    world.remove(torso)
    world.append(torso)
    ET.indent(root)
    return ET.tostring(root, encoding="unicode")


def _cache_dir() -> Path:
    env_dir = os.environ.get("IST_CACHE_DIR")
    uid = os.getuid() if hasattr(os, "getuid") else 0
    return Path(env_dir) if env_dir else Path(tempfile.gettempdir()) / f"ist-mjcf-{uid}"


def cached_model_path(name: str, xml: str) -> str:
    """Path of the cached MJCF file holding ``xml`` (written atomically once, named by its hash)."""
    digest = hashlib.sha256(xml.encode()).hexdigest()[:16]
    path = _cache_dir() / f"{name}-{digest}.xml"
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        try:
            with os.fdopen(fd, "w") as f:
                f.write(xml)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    return str(path)


def make_source(max_steps: int | None = None, **kwargs: Any) -> gymnasium.Env:
    """HalfCheetah-v5 (its reward, never terminates) on the generated cheetah model, tracking camera.

    ``max_steps`` (default 1000, the registered cap) is Gymnasium's TimeLimit, the one time limit;
    other keywords (``render_mode``, ``width``, ``height``) go to ``gymnasium.make``.
    """
    return gymnasium.make(SOURCE_ID, xml_file=cached_model_path("hc", cheetah_xml("hc")), camera_name="track",
                          max_episode_steps=HC_MAX_STEPS if max_steps is None else int(max_steps), **kwargs)
