# The first study's own params (ist.study.STUDIES["first"]): everything its units trained with, at the values
# they ran at. Apart from params.yaml, so that no experiment on the default pipeline (`dvc exp run -S ...`) moves
# the study: its stages (study/dvc.yaml) track this file only. A unit trains as the transfer stage would at these
# params with its own transfer keys in place (ist.study.plan.Unit.transfer_params: the family, the method, the
# study's seeds, episodes, threads and, in the arm, alpha). Changing a value here changes what every unit
# committed under study/runs ran with: leave it as it is; a new study gets a params file of its own.

seed: 0
device: auto
compile: true

transfer:          # as params.yaml's when the units ran (docs/transfer.md); env, methods, seeds, episodes, shards,
                   # threads and alpha are each unit's (above)
  env: hch
  methods: [ist, pst, pss, sac]
  seeds: [0]
  episodes: 20
  eval_episodes: 5       # deterministic episodes of the final policy, played with sampled and with mean skills
  max_steps: {ist: 500, pst: 500, pss: 1000, sac: 500}  # episode cap per method (the authors' code)
  hidden_sizes: [256, 256]
  lr: 0.001
  gamma: 0.99
  tau: 0.02
  batch_size: 256
  buffer_size: 100000
  learning_starts: 256
  alpha: auto
  dtype: float32
  skill_obs: terrain
  input_clip: 5.0
  checkpoint_every: 5000
  shards: 1
  threads: 2
  gifs: true

envs:              # Table 1 levels
  hch: {levels: [{d: 2.2, h: 0.3}, {d: 3.2, h: 0.3}, {d: 3.2, h: 0.35}]}
  hca: {levels: [{u: 8.0}, {u: 13.76}, {u: 19.5}]}
  hcu: {levels: [{h: 0.25}, {h: 0.3}, {h: 0.35}]}

study:             # Table 1 with seeds and intervals (docs/results.md, "The study")
  seeds: [0, 1, 2]       # every unit's seeds (transfer.seeds)
  episodes: 150          # training episodes a run (transfer.episodes)
  arm_alpha: 0.5         # the temperature arm: the authors' fixed transfer.alpha, on arm_levels
  arm_levels: [hch_d2.2_h0.3]  # the arm's levels by name (a unit a method and family, on these levels only)
  threads: 1             # torch threads a unit trains with (transfer.threads): two units side by side fill a 2-core
                         # CPU; a unit trains its runs (levels x seeds) as one population
  by_level: [ist, pst, pss, sac]  # methods whose units train one population a level instead (transfer.shards = the
                         # levels), each level written when done: a unit of one population (~2 h; PSS ~3.5 h) fits a
                         # session badly, a level (25-60 min) packs both cores (two levels side by side: `ist study
                         # train UNIT --level LEVEL` in two processes), and a fresh checkout resumes a unit at its
                         # first level not yet in git. The HCH units of IST, PST, SAC and auto-ist-hca ran as one
                         # population of 9 (their summaries: members 9, shards 1)
  budget:                # the paper's budget on our skills: IST and PSS on the hurdle column at 1,000 episodes a run
  - {episodes: 1000, methods: [ist, pss], levels: [hch_d2.2_h0.3]}  # (episodes-1000/ below the runs; SAC's: the
                         # authors' study, which reuses no skills)
