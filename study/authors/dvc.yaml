# The authors' study's pipeline (docs/results.md, "The authors' skills"): what it computes from its committed runs
# (study/authors/runs, written by `ist study train UNIT --study authors`), beside the first study's. Every stage
# reads the study's own params file (study/authors/params.yaml) and inputs (study/authors/inputs), never
# params.yaml or data/ (data/authors ships with the repository). `dvc repro study/authors/dvc.yaml` redraws it.
stages:
  tables:
    wdir: ../..
    cmd: python stages/study_beside.py --study authors
    deps:
    - stages/study_beside.py
    - ist/study
    - ist/report.py
    - study/authors/runs
    - study/runs                  # the first study's cells beside, and SAC's runs (study.reuse)
    params:
    - study/authors/params.yaml:
      - study
      - envs
      - transfer
    outs:
    - reports/study/authors/table.csv:
        cache: false
    - reports/study/authors/differences.csv:
        cache: false
    - reports/study/authors/table.md:
        cache: false
    - reports/study/authors/figures:
        cache: false
        persist: true
    metrics:
    - reports/study/authors/metrics.json:
        cache: false
  skills_alone:
    wdir: ../..
    cmd: python stages/study_skills.py --study authors
    deps:
    - stages/study_skills.py
    - ist/study/skills_alone.py
    - ist/study/inputs.py
    - ist/study/studies.py
    - ist/transfer.py
    - ist/authors.py
    - ist/envs.py
    - ist/source.py
    - ist/bodies.py
    - ist/distill.py
    - ist/diayn.py
    - study/authors/inputs
    - data/authors
    params:
    - study/authors/params.yaml:
      - study.methods
      - envs
      - transfer.max_steps
      - transfer.input_clip
      - transfer.skill_obs
    outs:
    - reports/study/authors/skills_alone.csv:
        cache: false
    - reports/study/authors/skills_alone.md:
        cache: false
  level:  # each run against the paper's 1,000-episode budget, and IQM and P(X > Y) over the nine levels
    wdir: ../..
    cmd: python stages/study_level.py --study authors
    deps:
    - stages/study_level.py
    - ist/study/budget.py
    - ist/study/aggregate.py
    - ist/study/load.py
    - ist/study/plan.py
    - ist/study/studies.py
    - ist/study/tables.py         # the paper's Table 1
    - ist/markdown.py
    - study/authors/runs
    - study/runs                  # SAC's runs (study.reuse)
    params:
    - study/authors/params.yaml:
      - study
      - envs
    outs:
    - reports/study/authors/budget.csv:
        cache: false
    - reports/study/authors/budget.md:
        cache: false
    - reports/study/authors/budget_differences.csv:
        cache: false
    - reports/study/authors/aggregate.csv:
        cache: false
    - reports/study/authors/aggregate.md:
        cache: false
  shared:  # how much of each final policy's control is one action on every joint (ist/study/shared.py)
    wdir: ../..
    cmd: python stages/study_shared.py --study authors
    deps:
    - stages/study_shared.py
    - ist/study/shared.py
    - ist/study/replay.py
    - ist/study/order.py
    - ist/study/load.py
    - ist/study/inputs.py
    - ist/study/plan.py
    - ist/study/studies.py
    - ist/transfer.py
    - ist/authors.py
    - ist/envs.py
    - ist/source.py
    - ist/bodies.py
    - ist/distill.py
    - ist/diayn.py
    - ist/sac
    - ist/markdown.py
    - study/authors/runs
    - study/authors/inputs
    params:
    - study/authors/params.yaml:
      - envs
      - transfer.max_steps
      - transfer.input_clip
      - transfer.skill_obs
    outs:
    - reports/study/authors/shared.csv:
        cache: false
    - reports/study/authors/shared.md:
        cache: false
