"""Stage skills_alone of study/dvc.yaml: every primitive and independent skill held alone on every Table 1 level.

Where a method never succeeds, this is the first measured cause to look at: how far each skill it
combines gets on its own, and whether any succeeds (ist/study/skills_alone.py says how), on the
study's skills (its inputs: study/inputs, the primitive skills in study/inputs/diayn) at its params
file (study/params.yaml).

Output: reports/study/skills_alone.csv (one row a skill set x skill x level) and skills_alone.md.

    python stages/study_skills.py [--study first] [--episodes 3]
"""

import argparse
import sys

import pandas as pd

from ist import pipeline
from ist.io import write_text
from ist.report import FAMILY_LABELS, level_label
from ist.study import inputs
from ist.study import skills_alone as sa
from ist.study.studies import FIRST, Study, get


def main(st: Study = FIRST, episodes: int = 3) -> None:
    params = st.load_params()
    inputs.require(st.inputs, what="skills_alone: ")
    rows = sa.skills_alone(params, inputs_dir=st.inputs, episodes=episodes)
    labels = {r["level"]: f"{FAMILY_LABELS[r['family']]} {level_label(r['geometry'])}" for r in rows}
    write_text(st.reports / "skills_alone.csv", pd.DataFrame(rows, columns=sa.COLUMNS).to_csv(index=False,
                                                                                             float_format="%.4g"))
    write_text(st.reports / "skills_alone.md", sa.skills_alone_markdown(rows, labels))
    print(sa.skills_alone_markdown(rows, labels))


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--study", default="first", help="which study (ist.study.STUDIES; default first)")
    ap.add_argument("--episodes", type=int, default=3, help="sampled episodes a skill and level (default 3)")
    a = ap.parse_args(sys.argv[1:])
    pipeline.run_stage(lambda: main(get(a.study), a.episodes))
