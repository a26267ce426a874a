"""Stage tables of study/dvc.yaml: the study's Table 1 with intervals, beside the paper; Fig. 7, success over training, Fig. 8.

Reads the study's runs (study/runs; layout in ist/study/__init__.py) at its params file (study/params.yaml) and
writes into its reports
  reports/study/table.csv      one row per method x level x temperature (DESIGN.md's contract)
  reports/study/differences.csv  IST minus each other method per level x temperature, with its 95 % interval
  reports/study/temperature.csv  each method at the arm's fixed alpha minus itself at auto, per arm level, with its interval
  reports/study/success_within.csv  per method x level: training episodes that succeeded within the shortest cap (500 steps; PSS's is 1,000)
  reports/study/table.md       Table 1's layout: alpha auto beside the paper, IST's differences, the alpha 0.5 arm, coverage
  reports/study/metrics.json   flat: <alpha>.<method>.<level>.{success_rate,ci_low,ci_high,mean_return,seeds,episodes}
  reports/study/figures/       return_<alpha>_<family>.png (Fig. 7), success_<alpha>_<family>.png (over env
                               steps in a study with a step budget, study.steps; else over episodes),
                               ist_<level>.{png,gif} (Fig. 8, where the policy exists, on the study's skills
                               and key states' bound, study/inputs; only those not drawn before: the ones
                               there are kept, and with --no-frames none is drawn)
Units not in the runs yet are skipped, and table.md says which.

    python stages/study_tables.py [--study first] [--no-frames] [--n-boot 10000]
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

from ist import pipeline, study
from ist.io import write_json, write_text
from ist.bodies import DEFAULT_BODY, get_body
from ist.params import ALL_METHODS, FAMILIES
from ist.study.studies import FIRST, Study, get


def _layout(params: dict) -> dict:
    """table.md's title and rows: the first study's Table 1 (the paper's four), or a study on another body (its
    methods, bias among them)."""
    if params["body"] == DEFAULT_BODY:
        return {}
    body = get_body(params["body"])
    return {"title": f"The {body.label} study: {', '.join(params['study']['methods'])} on its levels",
            "methods": [m for m in ALL_METHODS if m in params["study"]["methods"]]}


def main(st: Study = FIRST, frames: bool = True, n_boot: int = study.N_BOOT) -> None:
    """``st``'s reports from its runs; Fig. 8 draws on its inputs (the skills the IST policies trained on)."""
    params = st.load_params()
    out, root = Path(st.reports), st.runs
    levels = study.study_levels(params)
    expected = study.units(params)
    runs = study.load_runs(root)
    table = study.study_table(runs, n_boot=n_boot)
    caps = {m: study.episode_cap(params["transfer"], m) for m in ALL_METHODS}

    diffs = study.differences(runs, n_boot=n_boot)
    write_text(out / "table.csv", table.to_csv(index=False, float_format="%.6g"))
    write_text(out / "differences.csv", diffs.to_csv(index=False, float_format="%.6g"))
    temps = study.temperature_differences(runs, params["study"]["arm_alpha"], n_boot=n_boot)
    write_text(out / "temperature.csv", temps.to_csv(index=False, float_format="%.6g"))
    window = min(caps.values())  # the shortest episode cap: every method's successes on the same window
    write_text(out / "success_within.csv",
               study.success_within(runs, window).to_csv(index=False, float_format="%.6g"))
    write_text(out / "table.md", study.study_markdown(table, levels, expected, runs, caps=caps, diffs=diffs, temps=temps,
                                                      arm_alpha=params["study"]["arm_alpha"],
                                                      arm_levels=params["study"]["arm_levels"], **_layout(params)))
    write_json(out / "metrics.json", study.flat_metrics(table))

    arm_alpha = params["study"]["arm_alpha"]  # None: a study with no temperature arm
    x = "steps" if params["study"].get("steps") else "episodes"  # a step budget: its runs align in env steps
    with pipeline.output_dir(out / "figures") as fig:
        for alpha in ["auto"] + ([study.format_alpha(arm_alpha)] if arm_alpha is not None else []):
            shown = levels if alpha == "auto" else study.arm_only(levels, params["study"]["arm_levels"])
            for fam in FAMILIES:
                fam_levels = [lv for lv in shown if lv.family == fam]
                if not fam_levels:  # a family with no arm level
                    continue
                ret_png, succ_png = study.figure_files(alpha, fam)
                study.plot_curves(runs, fam_levels, fig / ret_png, kind="return", alpha=alpha, x=x)
                study.plot_curves(runs, fam_levels, fig / succ_png, kind="success", alpha=alpha, x=x)
        drawn = params["study"]["frames"]  # the methods whose final policies Fig. 8 draws
        if frames:
            # only the frames not drawn before: a replay on another CPU would draw another episode
            notes = [n for m in drawn for n in study.render_policy_frames(  # each note names its method's files
                runs, params, fig, method=m, inputs_dir=st.inputs, keep_dir=out / "figures")]
        else:  # the frames drawn before stay: the figures directory is swapped in whole
            kept = [shutil.copy2(f, fig) for m in drawn for f in sorted((out / "figures").glob(f"{m}_*"))
                    if f.suffix in (".png", ".gif")]
            notes = [f"frames: not redrawn (--no-frames); {len(kept)} files drawn before kept"]
    present = len({(r.alpha, r.method, r.level, r.seed) for r in runs})
    print(f"study: {present} runs in {root}, {len(table)} table rows")
    for n in notes:
        print(f"  Fig. 8 {n}")
    print(study.table_markdown(table, levels, methods=_layout(params).get("methods", study.METHODS)))


def cli(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--study", default="first", help="which study (ist.study.STUDIES; default first)")
    ap.add_argument("--no-frames", action="store_true", help="do not render Fig. 8 (the IST policy's frames)")
    ap.add_argument("--n-boot", type=int, default=study.N_BOOT, help="bootstrap draws (default 10000)")
    a = ap.parse_args(argv)
    pipeline.run_stage(lambda: main(get(a.study), not a.no_frames, a.n_boot))


if __name__ == "__main__":
    cli(sys.argv[1:])
