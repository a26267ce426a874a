"""Each skill alone on each target level: the first measured cause to look at where a method never succeeds.

Every primitive skill (DIAYN, the skills PST and PSS combine) and every independent skill (the
distilled network IST composes) is held constant for whole episodes on every Table 1 level: the
env action is that skill's action at every step (``SkillActionWrapper`` in ``select`` mode with
the skill's score the highest), with the skills seeing what they see in the transfer runs (the
same input bound and ``transfer.skill_obs``). Its actions are sampled as in training (``episodes``
episodes, the wrapper's generator seeded per episode) and also taken at their means (one episode).
Episodes last the IST/PST cap (``transfer.max_steps.ist``) or end at success.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ist.markdown import markdown_table

#: the skill sets measured: (name in the table, the method whose skills they are)
SKILL_SETS = (("primitive", "pst"), ("independent", "ist"))
#: and in a study of the authors' skills, their published independent skills too
PUBLISHED = ("published", "ist_published")


def skill_sets(params: Mapping[str, Any]) -> tuple[tuple[str, str], ...]:
    """The skill sets of a study: :data:`SKILL_SETS`, and :data:`PUBLISHED` where it trains ``ist_published``."""
    return SKILL_SETS + ((PUBLISHED,) if "ist_published" in params.get("study", {}).get("methods", ()) else ())


COLUMNS = ("skills", "skill", "family", "level", "episodes", "success_rate", "mean_final_x", "max_x",
           "mean_skill_success", "mean_skill_final_x")


def _episode(env, skill: int, seed: int, deterministic: bool) -> tuple[bool, float, float]:
    """One episode with skill ``skill`` held: (success, final torso x, largest torso x)."""
    env.deterministic = deterministic
    env.reset(seed=seed)
    scores = np.full(env.action_space.shape, -1.0)
    scores[skill] = 1.0
    xs, success = [], False
    while True:
        _, _, terminated, truncated, info = env.step(scores)
        xs.append(float(env.unwrapped.data.qpos[0]))
        success = success or bool(info["success"])
        if terminated or truncated:
            return success, xs[-1], max(xs)


def skills_alone(params: Mapping[str, Any], *, inputs_dir: str | Path = "study/inputs",
                 diayn_dir: str | Path | None = None, episodes: int = 3, seed: int = 0) -> list[dict[str, Any]]:
    """One row a (skill set, skill, level): columns :data:`COLUMNS` and the level's ``geometry``; x in metres.

    The skills are the study's (``inputs_dir``: its distilled skills, key states' bound and, in ``diayn/`` unless
    ``diayn_dir`` says otherwise, its primitive skills: ist.study.inputs); ``params`` the study's."""
    from ist import envs, transfer
    from ist.bodies import DEFAULT_BODY
    from ist.params import FAMILIES, level_name
    from ist.runs import STUDY_DIAYN
    from ist.study.inputs import bound

    tp, body = params["transfer"], params.get("body", DEFAULT_BODY)
    diayn_dir = Path(inputs_dir) / STUDY_DIAYN if diayn_dir is None else diayn_dir
    inputs = bound(inputs_dir, tp["input_clip"])
    cap = tp["max_steps"]["ist"] if isinstance(tp["max_steps"], Mapping) else tp["max_steps"]
    # every level of the study's envs (a study on another body may hold one family only)
    levels = [(fam, geom) for fam in FAMILIES if fam in params["envs"] for geom in params["envs"][fam]["levels"]]
    rows = []
    for name, method in skill_sets(params):
        skills = transfer.load_skills(method, inputs=inputs, skills_dir=inputs_dir, diayn_dir=diayn_dir, body=body)
        for family, geometry in levels:
            env = transfer.SkillActionWrapper(envs.make(family, body=body, max_steps=cap, **geometry), skills,
                                              "select", skill_obs=tp["skill_obs"], body=body)
            for k in range(skills.k):
                sampled = [_episode(env, k, seed + e, deterministic=False) for e in range(episodes)]
                mean = _episode(env, k, seed, deterministic=True)
                rows.append({"skills": name, "skill": k, "family": family, "level": level_name(family, geometry),
                             "geometry": dict(geometry),
                             "episodes": episodes, "success_rate": float(np.mean([s for s, _, _ in sampled])),
                             "mean_final_x": float(np.mean([x for _, x, _ in sampled])),
                             "max_x": float(max(m for _, _, m in sampled)), "mean_skill_success": float(mean[0]),
                             "mean_skill_final_x": mean[1]})
            env.close()
    return rows


def skills_alone_markdown(rows: list[dict[str, Any]], level_labels: Mapping[str, str]) -> str:
    """Two tables (primitive, independent): one row a skill, one column a level, ``final x m (success %)``."""
    out = []
    levels = list(dict.fromkeys(r["level"] for r in rows))
    for name in dict.fromkeys(r["skills"] for r in rows):
        sub = [r for r in rows if r["skills"] == name]
        if not sub:
            continue
        cells = {(r["skill"], r["level"]): f"{r['mean_final_x']:.1f} m" + (
            f" ({100 * r['success_rate']:.0f} %)" if r["success_rate"] > 0 else "") for r in sub}
        out += [f"**{name.capitalize()} skills** (final torso x over {sub[0]['episodes']} sampled episodes; "
                "success rate where above 0)", "",
                markdown_table(["skill", *(level_labels.get(lv, lv) for lv in levels)],
                               [[k, *(cells.get((k, lv), "") for lv in levels)] for k in sorted({r["skill"] for r in sub})])]
    return "\n".join(out)
