# The study (README, 'The study'): one frozen stage per finished unit, its runs in git; written by
# `python stages/study_unit.py --declare`. `dvc repro study/dvc.yaml:tables` redraws the reports;
# the default `dvc repro` (dvc.yaml) never runs a unit.
stages:
  auto-ist-hch:
    wdir: ..
    cmd: python stages/study_unit.py auto-ist-hch
    deps: &id001
    - stages/study_unit.py
    - ist/runs.py
    - ist/transfer.py
    - ist/executor.py
    - ist/sac
    - ist/envs.py
    - ist/source.py
    - ist/gl.py
    - ist/rollout.py
    - ist/distill.py
    - ist/diayn.py
    - ist/params.py
    - ist/study/plan.py
    - ist/study/record.py
    - ist/study/inputs.py
    - data/diayn
    - study/inputs
    params: &id002
    - seed
    - device
    - compile
    - transfer
    - envs
    - study
    outs:
    - study/runs/alpha-auto/ist/hch:
        cache: false
        persist: true
    frozen: true
  auto-pst-hch:
    wdir: ..
    cmd: python stages/study_unit.py auto-pst-hch
    deps: *id001
    params: *id002
    outs:
    - study/runs/alpha-auto/pst/hch:
        cache: false
        persist: true
    frozen: true
  auto-pss-hch:
    wdir: ..
    cmd: python stages/study_unit.py auto-pss-hch
    deps: *id001
    params: *id002
    outs:
    - study/runs/alpha-auto/pss/hch:
        cache: false
        persist: true
    frozen: true
  auto-sac-hch:
    wdir: ..
    cmd: python stages/study_unit.py auto-sac-hch
    deps: *id001
    params: *id002
    outs:
    - study/runs/alpha-auto/sac/hch:
        cache: false
        persist: true
    frozen: true
  auto-ist-hca:
    wdir: ..
    cmd: python stages/study_unit.py auto-ist-hca
    deps: *id001
    params: *id002
    outs:
    - study/runs/alpha-auto/ist/hca:
        cache: false
        persist: true
    frozen: true
  auto-pst-hca:
    wdir: ..
    cmd: python stages/study_unit.py auto-pst-hca
    deps: *id001
    params: *id002
    outs:
    - study/runs/alpha-auto/pst/hca:
        cache: false
        persist: true
    frozen: true
  auto-pss-hca:
    wdir: ..
    cmd: python stages/study_unit.py auto-pss-hca
    deps: *id001
    params: *id002
    outs:
    - study/runs/alpha-auto/pss/hca:
        cache: false
        persist: true
    frozen: true
  auto-sac-hca:
    wdir: ..
    cmd: python stages/study_unit.py auto-sac-hca
    deps: *id001
    params: *id002
    outs:
    - study/runs/alpha-auto/sac/hca:
        cache: false
        persist: true
    frozen: true
  auto-ist-hcu:
    wdir: ..
    cmd: python stages/study_unit.py auto-ist-hcu
    deps: *id001
    params: *id002
    outs:
    - study/runs/alpha-auto/ist/hcu:
        cache: false
        persist: true
    frozen: true
  auto-pst-hcu:
    wdir: ..
    cmd: python stages/study_unit.py auto-pst-hcu
    deps: *id001
    params: *id002
    outs:
    - study/runs/alpha-auto/pst/hcu:
        cache: false
        persist: true
    frozen: true
  auto-pss-hcu:
    wdir: ..
    cmd: python stages/study_unit.py auto-pss-hcu
    deps: *id001
    params: *id002
    outs:
    - study/runs/alpha-auto/pss/hcu:
        cache: false
        persist: true
    frozen: true
  auto-sac-hcu:
    wdir: ..
    cmd: python stages/study_unit.py auto-sac-hcu
    deps: *id001
    params: *id002
    outs:
    - study/runs/alpha-auto/sac/hcu:
        cache: false
        persist: true
    frozen: true
  0.5-ist-hch:
    wdir: ..
    cmd: python stages/study_unit.py 0.5-ist-hch
    deps: *id001
    params: *id002
    outs:
    - study/runs/alpha-0.5/ist/hch:
        cache: false
        persist: true
    frozen: true
  0.5-pst-hch:
    wdir: ..
    cmd: python stages/study_unit.py 0.5-pst-hch
    deps: *id001
    params: *id002
    outs:
    - study/runs/alpha-0.5/pst/hch:
        cache: false
        persist: true
    frozen: true
  0.5-pss-hch:
    wdir: ..
    cmd: python stages/study_unit.py 0.5-pss-hch
    deps: *id001
    params: *id002
    outs:
    - study/runs/alpha-0.5/pss/hch:
        cache: false
        persist: true
    frozen: true
  0.5-sac-hch:
    wdir: ..
    cmd: python stages/study_unit.py 0.5-sac-hch
    deps: *id001
    params: *id002
    outs:
    - study/runs/alpha-0.5/sac/hch:
        cache: false
        persist: true
    frozen: true
  tables:
    wdir: ..
    cmd: python stages/study_tables.py
    deps:
    - stages/study_tables.py
    - ist/study
    - ist/report.py
    - ist/render.py
    - study/runs/alpha-auto/ist/hch
    - study/runs/alpha-auto/pst/hch
    - study/runs/alpha-auto/pss/hch
    - study/runs/alpha-auto/sac/hch
    - study/runs/alpha-auto/ist/hca
    - study/runs/alpha-auto/pst/hca
    - study/runs/alpha-auto/pss/hca
    - study/runs/alpha-auto/sac/hca
    - study/runs/alpha-auto/ist/hcu
    - study/runs/alpha-auto/pst/hcu
    - study/runs/alpha-auto/pss/hcu
    - study/runs/alpha-auto/sac/hcu
    - study/runs/alpha-0.5/ist/hch
    - study/runs/alpha-0.5/pst/hch
    - study/runs/alpha-0.5/pss/hch
    - study/runs/alpha-0.5/sac/hch
    - study/inputs
    params:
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
    - ist/transfer.py
    - ist/envs.py
    - ist/source.py
    - ist/distill.py
    - ist/diayn.py
    - data/diayn
    - study/inputs
    params:
    - envs
    - transfer.max_steps
    - transfer.input_clip
    - transfer.skill_obs
    outs:
    - reports/study/skills_alone.csv:
        cache: false
    - reports/study/skills_alone.md:
        cache: false
