# The IST pipeline (paper Fig. 2-4). Each stage is one script in stages/ that lists itself and every ist module it
# runs in deps (tests/test_pipeline.py checks both ways), but for the plumbing every stage shares: ist/params.py,
# ist/pipeline.py, ist/io.py and what the params check imports (ist/bodies.py, ist/geometry.py, ist/methods.py)
# where the stage itself never reaches it; the params' values are tracked.
# `body` (halfcheetah | walker2d) picks the skills and levels every stage from collect_states_actions on uses.
# Its DIAYN skills train in their own stage each (pretrain_diayn, pretrain_diayn_walker2d), into their own place
# (data/diayn, data/diayn_walker2d), both shipped in git: a fresh clone's `dvc repro` trains neither.
# `dvc repro` runs it all; `dvc exp run -S transfer.env=hcu` reruns only transfer and tables.
stages:
  pretrain_diayn:
    cmd: python stages/pretrain_diayn.py
    deps:
      - stages/pretrain_diayn.py
      - ist/sac
      - ist/diayn.py
      - ist/bodies.py
      - ist/source.py       # the source env only: target envs (ist/envs.py) never retrain the skills
      - ist/gl.py
      - ist/rollout.py
      - ist/authors.py      # pretrain.source: authors imports the authors' skills (data/authors)
      - data/authors
    params:
      - seed
      - device
      - compile
      - pretrain
    outs:
      - data/diayn:          # the pretrained skills travel with the repository (git, not the DVC cache)
          cache: false
          persist: true
    metrics:
      - reports/diayn.json:
          cache: false
    plots:
      - reports/plots/diayn.tsv:
          cache: false
      - reports/diayn_length.tsv:
          cache: false

  pretrain_diayn_walker2d:  # the same DIAYN on Walker2d-v5 (ist/bodies.py), into its own place
    cmd: python stages/pretrain_diayn.py walker2d
    deps:
      - stages/pretrain_diayn.py
      - ist/sac
      - ist/diayn.py
      - ist/bodies.py
      - ist/source.py
      - ist/gl.py
      - ist/rollout.py
      - ist/authors.py      # the stage script imports it (pretrain.source: authors is the cheetah's)
    params:
      - seed
      - device
      - compile
      - pretrain_walker2d
    outs:
      - data/diayn_walker2d:  # shipped in git like the cheetah's
          cache: false
          persist: true
    metrics:
      - reports/study/walker2d/diayn.json:
          cache: false
    plots:
      - reports/study/walker2d/diayn.tsv:
          cache: false
      - reports/study/walker2d/diayn_length.tsv:
          cache: false

  collect_states_actions:
    cmd: python stages/collect_states_actions.py
    deps:
      - stages/collect_states_actions.py
      - ist/collect.py
      - ist/diayn.py
      - ist/authors.py      # pretrain.source: authors: their skills are read through it
      - ist/sac
      - ist/source.py
      - ist/gl.py
      - ist/rollout.py
      - ist/bodies.py
      - data/diayn
      - data/diayn_walker2d
    params:
      - seed
      - device
      - body
      - collect
    outs:
      - data/collect:
          persist: true
    metrics:
      - reports/collect.json:
          cache: false

  pca_fastica:
    cmd: python stages/pca_fastica.py
    deps:
      - stages/pca_fastica.py
      - ist/bodies.py       # the key states' body, checked and passed on
      - ist/ica.py
      - ist/collect.py
      - ist/report.py
      - ist/methods.py      # report.py's labels
      - data/collect
    params:
      - seed
      - body
      - ica
      - pretrain.n_skills
      - pretrain_walker2d.n_skills
    outs:
      - data/ica:
          persist: true
      - reports/figures/pca_spectrum.png:
          cache: false
    metrics:
      - reports/ica.json:
          cache: false

  distill_skills:
    cmd: python stages/distill_skills.py
    deps:
      - stages/distill_skills.py
      - ist/bodies.py
      - ist/distill.py
      - ist/report.py
      - ist/methods.py      # report.py's labels
      - data/collect
      - data/ica
    params:
      - seed
      - body
      - distill
    outs:
      - data/skills:
          persist: true
      - reports/figures/distill_loss.png:
          cache: false
    metrics:
      - reports/distill.json:
          cache: false
    plots:
      - reports/plots/distill.tsv:
          cache: false

  transfer:
    matrix:
      method: ${transfer.methods}
    cmd: python stages/transfer.py ${item.method}
    deps:
      - stages/transfer.py
      - ist/runs.py
      - ist/transfer.py
      - ist/methods.py      # the methods' records
      - ist/executor.py
      - ist/sac
      - ist/envs.py
      - ist/geometry.py
      - ist/source.py
      - ist/gl.py
      - ist/rollout.py
      - ist/distill.py      # ist's skills
      - ist/diayn.py        # pst's and pss's
      - ist/authors.py      # ist_published's (one deps list serves every method of the matrix)
      - ist/params.py       # level names: the runs' directories
      - ist/bodies.py
      - data/authors       # ist_published composes IcaNet.115.pt
      - data/diayn
      - data/diayn_walker2d
      - data/skills
      - data/collect       # the key states S~ bound every skill method's inputs (transfer.input_clip)
    params:
      - seed
      - device
      - compile
      - body
      - transfer
      - envs
      - ica.n_components   # bias composes IST's |Z^| zero skills
    outs:
      - data/transfer/${item.method}:
          persist: true

  tables:
    cmd: python stages/tables.py
    deps:
      - stages/tables.py
      - ist/report.py
      - ist/methods.py      # the methods' labels and colours
      - ist/markdown.py
      - ist/render.py
      - ist/envs.py
      - ist/geometry.py
      - ist/source.py
      - ist/gl.py
      - ist/transfer.py     # Fig. 8: the final IST policy replayed
      - ist/distill.py
      - ist/rollout.py
      - ist/sac
      - ist/diayn.py
      - ist/authors.py
      - ist/params.py
      - ist/study/__init__.py  # the table, its interval and its metrics are the studies'
      - ist/study/bootstrap.py
      - ist/study/figures.py
      - ist/study/frames.py
      - ist/study/load.py
      - ist/study/plan.py
      - ist/study/studies.py
      - ist/study/tables.py
      - ist/bodies.py
      - data/transfer
      - data/diayn
      - data/diayn_walker2d
      - data/skills
      - data/collect
      - reports/diayn_length.tsv
      - reports/study/walker2d/diayn_length.tsv
    params:
      - body
      - transfer
      - envs
      - pretrain.n_skills
      - pretrain.gifs
      - pretrain.episode_steps
      - pretrain_walker2d.n_skills
      - pretrain_walker2d.gifs
      - pretrain_walker2d.episode_steps
    outs:
      - reports/table.md:
          cache: false
      - reports/table.csv:
          cache: false
      - reports/figures/transfer:
          cache: false
          persist: true
      - reports/figures/envs.png:
          cache: false
      - reports/figures/skills:
          cache: false
          persist: true
      - reports/figures/skills.png:
          cache: false
      - reports/figures/diayn_length.png:
          cache: false
      - reports/plots/transfer:
          cache: false
          persist: true
    metrics:
      - reports/metrics.json:
          cache: false

plots:
  - diayn_training:
      template: linear
      x: episode
      y:
        reports/plots/diayn.tsv: [return, disc_accuracy, entropy]
      title: DIAYN training (return, running discriminator accuracy, policy entropy per episode)
      y_label: value
  - distill_loss:
      x: epoch
      y:
        reports/plots/distill.tsv: [train_kl, val_kl, test_kl]
      title: Distillation loss (Fig. 6; validation picks the epoch, test is reported)
      y_label: KL
  - distill_nmse:
      x: epoch
      y:
        reports/plots/distill.tsv: [val_nmse, test_nmse]
      title: Normalised error of the distilled mean action (MSE / Var of mu, held-out trajectories)
      y_label: nMSE
  - reports/plots/transfer:
      x: episode
      y: [ist, pst, pss, sac]
      title: Return per training episode (Fig. 7)
      y_label: return
