# The second study's own params (ist.study.STUDIES["authors"]): Table 1 on the authors' published skills
# (pretrain.source: authors; their inputs in study/authors/inputs), run as the first study was (study/params.yaml:
# the same transfer SAC, caps, seeds and episodes), with their skills seeing the world height as in the authors'
# code. Apart from params.yaml, so that no experiment on the default pipeline moves it. Leave the values as they
# are once a unit is committed: they are what every unit under study/authors/runs ran with.

seed: 0
device: auto
compile: true

transfer:          # as params.yaml's when the units ran (docs/transfer.md); env, methods, seeds, episodes, shards,
                   # threads and alpha are each unit's (above)
  env: hch
  methods: [ist_published, bias, ist, pst, pss]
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
  skill_obs: world        # their skills saw the world height (the authors' code); the first study: terrain
  input_clip: 5.0
  checkpoint_every: 5000
  shards: 1
  threads: 2
  gifs: true

envs:              # Table 1 levels
  hch: {levels: [{d: 2.2, h: 0.3}, {d: 3.2, h: 0.3}, {d: 3.2, h: 0.35}]}
  hca: {levels: [{u: 8.0}, {u: 13.76}, {u: 19.5}]}
  hcu: {levels: [{h: 0.25}, {h: 0.3}, {h: 0.35}]}

study:             # Table 1 on the authors' skills (docs/results.md, "The authors' skills")
  seeds: [0, 1, 2]       # every unit's seeds (transfer.seeds)
  episodes: 150          # training episodes a run (transfer.episodes), as in the first study
  methods: [ist_published, bias, pst, pss, ist]  # the order they train in (the issue's); SAC uses no skills: reused
  arm_alpha: null        # no temperature arm
  arm_levels: null
  threads: 1             # torch threads a unit trains with: two units side by side fill a 2-core CPU
  by_level: [pst, pss, ist]  # one population a level, each written when done (their episodes mostly run to the cap);
                         # ist_published and bias succeed often and early: one population of 9 a family
  budget:                # the paper's budget, 1,000 episodes a run, compared with the paper in level, not in order
                         # (episodes-1000/ below the runs): each group's methods on each of its levels
  - {episodes: 1000, methods: [ist_published], levels: [hcu_h0.3]}
  - {episodes: 1000, methods: [bias, ist_published, pst, pss, sac], levels: [hch_d2.2_h0.3]}  # the hurdle column
  slab: {methods: [ist_published, bias], levels: [hca_u8, hca_u13.76]}  # the ramp as the authors built it
                         # (envs.hca.layout: slab) beside today's, at the grid's seeds and episodes
  reuse: {sac: first}    # SAC's runs are the first study's (no skills: the same runs); bias's serve both tables
