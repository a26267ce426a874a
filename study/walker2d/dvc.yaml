# The Walker2d study's pipeline (docs/results.md, "A second body"): what it computes from its inputs
# (study/walker2d/inputs: Walker2d's DIAYN skills, distilled at params.yaml's values) and its committed runs
# (study/walker2d/runs, written by `ist study train UNIT --study walker2d`). Every stage reads the study's own
# params file and inputs, never params.yaml or data/. `dvc repro study/walker2d/dvc.yaml` redraws it.
stages:
  tables:
    wdir: ../..
    cmd: python stages/study_tables.py --study walker2d
    deps:
    - stages/study_tables.py
    - ist/study
    - ist/report.py
    - ist/render.py
    - ist/bodies.py
    - study/walker2d/runs
    - study/walker2d/inputs       # Fig. 8 plays the IST policies on the skills they trained on
    params:
    - study/walker2d/params.yaml:
      - body
      - study
      - envs
      - transfer.max_steps
      - transfer.eval_episodes
      - transfer.input_clip
      - transfer.skill_obs
    outs:
    - reports/study/walker2d/table.csv:
        cache: false
    - reports/study/walker2d/differences.csv:
        cache: false
    - reports/study/walker2d/table.md:
        cache: false
    - reports/study/walker2d/success_within.csv:
        cache: false
    - reports/study/walker2d/temperature.csv:
        cache: false
    - reports/study/walker2d/figures:
        cache: false
        persist: true
    metrics:
    - reports/study/walker2d/metrics.json:
        cache: false
  skills_alone:
    wdir: ../..
    cmd: python stages/study_skills.py --study walker2d
    deps:
    - stages/study_skills.py
    - ist/study/skills_alone.py
    - ist/study/inputs.py
    - ist/study/studies.py
    - ist/transfer.py
    - ist/envs.py
    - ist/source.py
    - ist/bodies.py
    - ist/distill.py
    - ist/diayn.py
    - study/walker2d/inputs
    params:
    - study/walker2d/params.yaml:
      - body
      - envs
      - transfer.max_steps
      - transfer.input_clip
      - transfer.skill_obs
    outs:
    - reports/study/walker2d/skills_alone.csv:
        cache: false
    - reports/study/walker2d/skills_alone.md:
        cache: false
  shared:  # how much of each final policy's control is one action on every joint (ist/study/shared.py)
    wdir: ../..
    cmd: python stages/study_shared.py --study walker2d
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
    - study/walker2d/runs
    - study/walker2d/inputs
    params:
    - study/walker2d/params.yaml:
      - body
      - envs
      - transfer.max_steps
      - transfer.input_clip
      - transfer.skill_obs
    outs:
    - reports/study/walker2d/shared.csv:
        cache: false
    - reports/study/walker2d/shared.md:
        cache: false
