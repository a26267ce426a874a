"""Fig. 8 of the study: frames of a method's final policy on each family (IST's, the paper's figure; any
method's a study's ``study.frames`` names)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Sequence

from ist.params import FAMILIES
from ist.report import METHOD_LABELS
from ist.study.load import Run
from ist.study.plan import episode_cap, format_alpha, study_levels


def render_ist_frames(runs: Sequence[Run], params: Mapping[str, Any], out_dir: str | Path, **kw: Any) -> list[str]:
    """Fig. 8: :func:`render_policy_frames` of the IST policies (``ist_<level>.png`` strip and ``.gif``)."""
    return render_policy_frames(runs, params, out_dir, method="ist", **kw)


def render_policy_frames(runs: Sequence[Run], params: Mapping[str, Any], out_dir: str | Path, *, method: str = "ist",
                         inputs_dir: str | Path = "study/inputs", keep_dir: str | Path | None = None,
                         alpha: str = "auto", which: str = "last", n_frames: int = 6) -> list[str]:
    """Frames of ``method``'s final policy on each family (``<method>_<level>.png`` strip and ``.gif``).

    For each family, the ``method`` run of the lowest seed at ``alpha`` on its hardest level
    (``which="last"``, the family's last level) or on every level (``"all"``), rendered as
    ``stages/tables.py`` does (deterministic policy, skills sampled), on the study's body. Needs the run's
    ``policy.pt`` and the study's skills and key states' bound (``inputs_dir``: ist.study.inputs);
    whatever is missing is skipped. A level whose two files are in ``keep_dir`` (the frames drawn
    before) is copied from there, not redrawn: a replay on another CPU rounds into another episode.
    Returns one line a level: what was written, or why not.
    """
    if which not in ("last", "all"):
        raise ValueError(f"which must be 'last' or 'all', got {which!r}")
    alpha = format_alpha(alpha)
    method_runs: dict[str, list[Run]] = {}
    for r in runs:
        if r.method == method and r.alpha == alpha:
            method_runs.setdefault(r.level, []).append(r)
    notes: dict[str, str] = {}  # by level, in Table 1's order
    todo: list[Run] = []
    for fam in FAMILIES:
        fam_levels = study_levels(params, [fam])
        for lv in (fam_levels[-1:] if which == "last" else fam_levels):
            rs = sorted(method_runs.get(lv.name, []), key=lambda r: r.seed)
            policy = rs[0].path / "policy.pt" if rs else None
            notes[lv.name] = "to do"
            if policy is None:
                notes[lv.name] = f"{lv.name}: skipped, no {METHOD_LABELS.get(method, method)} run at alpha {alpha}"
            elif not policy.exists():
                notes[lv.name] = f"{lv.name}: skipped, {policy} is missing"
            elif keep_dir is not None and all((Path(keep_dir) / f"{method}_{lv.name}{x}").exists()
                                              for x in (".png", ".gif")):
                import shutil

                for x in (".png", ".gif"):
                    shutil.copy2(Path(keep_dir) / f"{method}_{lv.name}{x}", Path(out_dir) / f"{method}_{lv.name}{x}")
                notes[lv.name] = f"{lv.name}: {method}_{lv.name}.png, {method}_{lv.name}.gif kept (drawn before)"
            else:
                todo.append(rs[0])
    from ist.study import inputs as study_inputs

    bad = study_inputs.problems(inputs_dir) if todo else []
    if bad:
        for r in todo:
            notes[r.level] = f"{r.level}: skipped, {'; '.join(bad)}"
        todo = []
    if todo:
        from ist import executor
        from ist.render import render_frames, save_gif, save_strip
        from ist.study.replay import final_policy_env

        out_dir = Path(out_dir)
        for r in todo:
            # the policy as trained and evaluated: deterministic, its skills sampled (as stages/tables.py draws it)
            agent, env = final_policy_env(r, params, inputs_dir=inputs_dir, render_mode="rgb_array", width=320,
                                          height=240)
            cap = r.max_steps or episode_cap(params["transfer"], method)
            with executor.torch_threads(r.threads):  # as it trained: another count rounds it into another episode
                frames = render_frames(env, policy=lambda o, a=agent: a.act(o, deterministic=True), steps=cap,
                                       every=4)
            save_gif(frames, out_dir / f"{method}_{r.level}.gif", fps=5)
            save_strip(frames, out_dir / f"{method}_{r.level}.png", n=n_frames)
            notes[r.level] = f"{r.level}: {method}_{r.level}.png, {method}_{r.level}.gif (seed {r.seed})"
    return list(notes.values())
