"""The source env ``hc``: the body's own Gymnasium env (HalfCheetah-v5, Walker2d-v5) on its generated model.

This module holds only what the source env needs, so that the DIAYN stage (which trains on
``hc`` alone) depends on it and not on the target envs of :mod:`ist.envs`: editing an
obstacle never retrains the pretrained skills. :mod:`ist.envs` builds the target models on
:func:`cheetah_xml` and re-exports :data:`SOURCE_OBS_DIM` and ``make("hc")``.

The stock ``half_cheetah.xml`` that Gymnasium ships has a deprecated ``settotalmass="14"``
(MuJoCo 4 warns); it is replaced by the equivalent geom density, so the compiled cheetah has
the same masses and inertias as HalfCheetah-v5's (tested on the compiled arrays). Generated XML
is cached in ``$IST_CACHE_DIR`` (default ``<tmp>/ist-mjcf-<uid>``) under its content hash,
written atomically (temporary file + rename), so concurrent processes are safe.

Every function takes the body (:mod:`ist.bodies`, default ``halfcheetah``): Walker2d's stock
``walker2d_v5.xml`` needs no such fix and is generated the same way, obstacles after its floor.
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

from ist.bodies import DEFAULT_BODY, SOURCE_OBS_DIM, get_body  # noqa: E402,F401



def stock_xml_path(body: str = DEFAULT_BODY) -> Path:
    """Gymnasium's stock model of ``body`` (``half_cheetah.xml``, ``walker2d_v5.xml``)."""
    return Path(gymnasium.__file__).parent / "envs" / "mujoco" / "assets" / get_body(body).stock_xml


@functools.lru_cache(maxsize=1)
def cheetah_density() -> float:
    """Geom density that gives the stock total mass (14 kg) without ``settotalmass``."""
    root = ET.parse(stock_xml_path("halfcheetah")).getroot()
    compiler = root.find("compiler")
    total = float(compiler.attrib.pop("settotalmass"))
    model = mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))
    default_density = 1000.0  # MuJoCo's default geom density
    return default_density * total / float(model.body_mass.sum())


def cheetah_xml(name: str, add_world: Callable[[ET.Element], None] | None = None) -> str:
    """MJCF text of the cheetah, model name ``cheetah-<name>``: :func:`body_xml` of ``halfcheetah``."""
    return body_xml(DEFAULT_BODY, name, add_world)


def body_xml(body: str, name: str, add_world: Callable[[ET.Element], None] | None = None) -> str:
    """MJCF text of ``body``'s model, named ``<prefix>-<name>``; ``add_world(worldbody)`` adds obstacles.

    Whatever ``add_world`` adds lands after the floor and before the body's torso. The cheetah's
    ``settotalmass`` becomes the equivalent geom density; Walker2d's model is Gymnasium's as it is.
    """
    b = get_body(body)
    root = ET.parse(stock_xml_path(body)).getroot()
    root.set("model", f"{b.model_prefix}-{name}")
    if body == "halfcheetah":
        root.find("compiler").attrib.pop("settotalmass", None)
        root.find("default").find("geom").set("density", repr(cheetah_density()))  # replaces settotalmass
    world = root.find("worldbody")
    if add_world is not None:
        add_world(world)
    # obstacles right after the floor, before the body's torso
    torso = world.find("body")
    world.remove(torso)
    world.append(torso)
    ET.indent(root)
    return ET.tostring(root, encoding="unicode")


def model_stem(body: str, name: str) -> str:
    """The cache name of env ``name``'s model on ``body``: the cheetah's as before bodies, ``<prefix>-<name>``
    for another."""
    return name if body == DEFAULT_BODY else f"{get_body(body).model_prefix}-{name}"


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


def make_source(max_steps: int | None = None, body: str = DEFAULT_BODY, **kwargs: Any) -> gymnasium.Env:
    """The body's source env on its generated model, tracking camera: HalfCheetah-v5 (its reward, never
    terminates) or Walker2d-v5 (its reward, ends when the walker falls, as Gymnasium's does).

    ``max_steps`` (default 1000, the registered cap) is Gymnasium's TimeLimit, the one time limit;
    other keywords (``render_mode``, ``width``, ``height``) go to ``gymnasium.make``.
    """
    b = get_body(body)
    xml = cached_model_path(model_stem(body, "hc"), body_xml(body, "hc"))
    return gymnasium.make(b.source_id, xml_file=xml, camera_name="track",
                          max_episode_steps=b.source_max_steps if max_steps is None else int(max_steps), **kwargs)
