"""Stage shared of a study's dvc.yaml: how much of each final policy's control is one action on every joint.

IST's composite on skills whose actions are near 0 is clip(b) on every joint, the ``bias`` method's
action; this measures it for every committed run of the study, from the control its body receives over
one episode of the final policy (ist/study/shared.py says how), on the study's skills (its inputs)
at its params file.

Output: reports/study[/<study>]/shared.csv (one row a run) and shared.md.

    python stages/study_shared.py [--study first]
"""

import argparse
import sys

from ist import pipeline
from ist.study.shared import write_shared
from ist.study.studies import get

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--study", default="first", help="which study (ist.study.STUDIES; default first)")
    a = ap.parse_args(sys.argv[1:])
    pipeline.run_stage(lambda: write_shared(get(a.study)))
