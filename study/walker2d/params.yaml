# The Walker2d study (issue 51; docs/results.md, "A second body"): IST, PST, PSS, SAC and bias on Walker2d's
# hurdles, to tell the method from the cheetah. Its units train with `ist study train UNIT --study walker2d` on
# the study's own inputs (study/walker2d/inputs: Walker2d's DIAYN skills, distilled at params.yaml's values),
# never on params.yaml or data/. How its levels and budget were chosen: study/walker2d/flat (`ist study flat`).
seed: 0
device: auto
compile: true
body: walker2d

transfer:          # as params.yaml's (docs/transfer.md), with Walker2d-v5's 1,000-step cap for every method;
                   # env, methods, seeds, episodes, steps, shards and threads are each unit's (below)
  env: hch
  methods: [ist, pst, pss, sac, bias]
  seeds: [0]
  episodes: 20
  eval_episodes: 5       # deterministic episodes of the final policy, played with sampled and with mean skills
  max_steps: {ist: 1000, pst: 1000, pss: 1000, sac: 1000}  # Walker2d-v5's cap; bias takes ist's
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
  threads: 1
  gifs: true

envs:              # the hurdle family on Walker2d: its gait on flat ground reaches d = 2.2 m in 65 % of episodes
                   # (actions sampled as in training), 40 % over h = 0.1 and 15 % over h = 0.2 (flat/hurdles.csv)
  hch: {levels: [{d: 2.2, h: 0.1}, {d: 2.2, h: 0.2}]}

study:
  seeds: [0, 1, 2]       # every unit's seeds (transfer.seeds)
  episodes: 100000       # never reached: the step budget ends each run first
  steps: 120000          # env steps a run: about 4x the 28,700 SAC needs before it walks on flat ground
                         # (flat/seed0); 30 runs x 120,000 = 3.6 M member-steps (issue 51: at most about 4 M)
  methods: [sac, bias, ist, pst, pss]  # the order they train in: sac and bias need no DIAYN skills
  arm_alpha: null        # no temperature arm
  arm_levels: null
  threads: 1             # torch threads a unit trains with: two units side by side fill a 2-core CPU
  by_level: [ist, pst, pss, sac, bias]  # one population a level, each written when done (a resumable unit)
  frames: [ist, bias, sac]  # Fig. 8 of each: one action on all six joints, and six free joints, beside IST
