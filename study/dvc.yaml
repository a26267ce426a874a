# The first study's pipeline (docs/results.md, "The study"): what it computes from its committed runs. A unit's
# runs (study/runs/<alpha>/<method>/<family>/) are not a stage's output: they are committed data, written once by
# `ist study train UNIT` with the record of what made them (each run's summary.json), and a dep of the stages below.
# Every stage here reads the study's own params file (study/params.yaml) and inputs (study/inputs), never
# params.yaml or data/: no experiment on the default pipeline moves it. `dvc repro study/dvc.yaml` redraws the
# reports; the default `dvc repro` (dvc.yaml) never runs these stages. The authors' study (Table 1 on the authors'
# published skills) has its own: study/authors/dvc.yaml.
stages:
  tables:
    wdir: ..
    cmd: python stages/study_tables.py
    deps:
    - stages/study_tables.py
    - ist/study
    - ist/report.py
    - ist/render.py
    - study/runs
    - study/inputs
    params:
    - study/params.yaml:
      - study
      - envs
      - transfer.max_steps
      - transfer.eval_episodes
      - transfer.input_clip
      - transfer.skill_obs
    outs:
    - reports/study/table.csv:
        cache: false
    - reports/study/differences.csv:
        cache: false
    - reports/study/table.md:
        cache: false
    - reports/study/success_within.csv:
        cache: false
    - reports/study/temperature.csv:
        cache: false
    - reports/study/figures:
        cache: false
        persist: true
    metrics:
    - reports/study/metrics.json:
        cache: false
  skills_alone:
    wdir: ..
    cmd: python stages/study_skills.py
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
    - study/inputs
    params:
    - study/params.yaml:
      - envs
      - transfer.max_steps
      - transfer.input_clip
      - transfer.skill_obs
    outs:
    - reports/study/skills_alone.csv:
        cache: false
    - reports/study/skills_alone.md:
        cache: false
  level:  # each run against the paper's 1,000-episode budget, and IQM and P(X > Y) over the nine levels
    wdir: ..
    cmd: python stages/study_level.py --study first
    deps:
    - stages/study_level.py
    - ist/study/budget.py
    - ist/study/aggregate.py
    - ist/study/load.py
    - ist/study/plan.py
    - ist/study/studies.py
    - ist/study/tables.py         # the paper's Table 1
    - ist/markdown.py
    - study/runs
    params:
    - study/params.yaml:
      - study
      - envs
    outs:
    - reports/study/budget.csv:
        cache: false
    - reports/study/budget.md:
        cache: false
    - reports/study/budget_differences.csv:
        cache: false
    - reports/study/aggregate.csv:
        cache: false
    - reports/study/aggregate.md:
        cache: false
  untrained_rollouts:  # each method's untrained policy and random actions on every level: it reads no run
    wdir: ..
    cmd: python stages/study_untrained_rollouts.py
    deps:
    - stages/study_untrained_rollouts.py
    - ist/study/untrained.py
    - ist/study/inputs.py
    - ist/study/plan.py
    - ist/study/studies.py
    - ist/transfer.py
    - ist/runs.py
    - ist/methods.py
    - ist/sac
    - ist/envs.py
    - ist/geometry.py
    - ist/source.py
    - ist/bodies.py
    - ist/gl.py
    - ist/diayn.py
    - ist/distill.py
    - ist/authors.py
    - ist/params.py
    - ist/io.py
    - ist/pipeline.py
    - study/inputs
    - study/authors/inputs
    - data/authors/IcaNet.115.pt  # ist_published's skills
    params:
    - study/params.yaml:
      - envs
      - study.seeds
      - transfer.max_steps
      - transfer.learning_starts
      - transfer.hidden_sizes
      - transfer.input_clip
      - transfer.skill_obs
    - study/authors/params.yaml:
      - envs
      - study.seeds
      - transfer.max_steps
      - transfer.learning_starts
      - transfer.hidden_sizes
      - transfer.input_clip
      - transfer.skill_obs
    outs:
    - reports/study/untrained_seeds.csv:
        cache: false
  untrained:  # success before learning, pooled, and the paper's cells against the runs' episodes before learning
    wdir: ..
    cmd: python stages/study_untrained.py
    deps:
    - stages/study_untrained.py
    - ist/study/before_learning.py
    - ist/study/untrained.py      # the rollouts' file
    - ist/study/plan.py
    - ist/study/studies.py
    - ist/study/tables.py         # the paper's Table 1
    - ist/params.py
    - ist/io.py
    - ist/markdown.py
    - ist/report.py
    - ist/pipeline.py
    - reports/study/untrained_seeds.csv
    - study/runs                  # their episodes.tsv: the episodes begun before learning
    - study/authors/runs
    params:
    - study/params.yaml:
      - envs
      - transfer.max_steps
      - transfer.learning_starts
    - study/authors/params.yaml:
      - transfer.max_steps
    outs:
    - reports/study/untrained.csv:
        cache: false
    - reports/study/untrained.md:
        cache: false
  shared:  # how much of each final policy's control is one action on every joint (ist/study/shared.py)
    wdir: ..
    cmd: python stages/study_shared.py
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
    - study/runs
    - study/inputs
    params:
    - study/params.yaml:
      - envs
      - transfer.max_steps
      - transfer.input_clip
      - transfer.skill_obs
    outs:
    - reports/study/shared.csv:
        cache: false
    - reports/study/shared.md:
        cache: false
