# Every knob of the pipeline. Grouped by stage; each stage tracks its own group(s) in dvc.yaml.
# Change one with `dvc exp run -S group.key=value`; compare runs with `dvc metrics diff` / `dvc exp show`.
# Defaults are sized so that `dvc repro` finishes in under an hour on a 2-core CPU; the paper's
# scale is given beside each key where it differs (the README has the single command for it).

seed: 0            # master seed: every stage derives its generators from it
device: auto       # auto | cpu | cuda   (auto = cuda when a GPU is visible)
compile: true      # torch.compile the SAC update (faster; the same numbers as eager up to float rounding)
body: halfcheetah  # halfcheetah | walker2d: the body every stage from collect_states_actions on works on (ist/bodies.py),
                   # on that body's pretrained skills (data/diayn, data/diayn_walker2d) and levels (envs, envs.walker2d)

pretrain:          # DIAYN on the source env hc (paper Sec. 3, Eq. 1-2)
  source: diayn          # diayn: train the skills here | authors: import the authors' six published skills
                         # (data/authors/ActorCritic.6000.pt; seconds; the keys below but n_skills do not apply)
  n_skills: 6            # |Z|, primitive skills (paper: 6)
  steps: 400000          # env steps of DIAYN training (README: skills against pretraining length)
  milestones: [50000, 100000, 200000, 300000]  # the skills are also measured here (reports/diayn_length.tsv)
  episode_steps: 250     # steps per DIAYN episode; a skill is drawn per episode
  hidden_sizes: [256, 256]       # policy and Q networks
  disc_hidden_sizes: [256, 256]  # discriminator q(z|s')
  policy_lr: 0.0003
  q_lr: 0.0003
  disc_lr: 0.0003
  disc_features: x_velocity  # full | qvel | x_velocity: what the discriminator q(z|f(s')) sees of the observation
                         # (full = the paper's DIAYN; qvel = the 9 velocities; x_velocity = torso forward velocity)
  healthy_reward: 0.0    # added to DIAYN's reward on each step that does not fall (0: the paper's DIAYN; the
                         # cheetah never falls)
  batch_size: 256
  buffer_size: 100000
  learning_starts: 5000  # random actions (and no updates) before this many steps
  gamma: 0.99
  tau: 0.005
  alpha: 0.1             # fixed entropy scale beta of Eq. 1 (DIAYN uses 0.1); or "auto"
  dtype: float32         # float32 | bfloat16 (autocast of DIAYN's update products; weights stay float32)
  eval_episodes: 2       # fresh rollouts per skill for the discriminator accuracy metric
  checkpoint_every: 10000  # env steps between resumable checkpoints
  gifs: true             # render one GIF per skill into reports/figures/skills/

pretrain_walker2d: # DIAYN on Walker2d-v5 (stage pretrain_diayn_walker2d; skills in data/diayn_walker2d): pretrain's keys.
                   # Its episodes end when the walker falls, as Walker2d-v5's do (docs/skills.md, "Walker2d")
  source: diayn          # diayn only: the authors' published skills are HalfCheetah's
  n_skills: 6
  steps: 600000           # more steps resume the same run (its checkpoint is not keyed by steps or milestones)
  milestones: [100000, 200000, 300000, 400000, 500000]
  episode_steps: 250     # a skill a 2 s episode (Walker2d steps are 0.008 s), or until it falls
  hidden_sizes: [256, 256]
  disc_hidden_sizes: [256, 256]
  policy_lr: 0.0003
  q_lr: 0.0003
  disc_lr: 0.0003
  disc_features: x_velocity  # what tells the skills apart: how fast the torso goes forward
  healthy_reward: 1.0    # + Walker2d-v5's healthy reward on each step that does not fall (docs/skills.md)
  batch_size: 256
  buffer_size: 600000
  learning_starts: 5000
  gamma: 0.99
  tau: 0.005
  alpha: 0.1
  dtype: float32
  eval_episodes: 2
  checkpoint_every: 10000
  gifs: true

collect:           # Eq. 3-4: key states S~ and primitive actions A_z
  L: 20                  # trajectories per skill (held-out distillation KL falls with L: reports/distill_sweep.tsv)
  T: 250                 # steps per trajectory (paper: 250; Fig. 6 also 150)
  K: 100                 # actions sampled per (skill, state), >= 4: mu, sigma of Eq. 8 are K-sample estimates
  sampling: skills       # skills = the paper's key subset; random = Fig. 6 ablation (uniform-random policy)

ica:               # Eq. 5-7: PCA spectrum (Fig. 1), |Z^| and FastICA
  n_components: 3        # |Z^| (the paper's 3); auto = the fewest components reaching `variance`
                         # (our DIAYN skills are less correlated than the paper's: auto picks 6, see README)
  variance: 0.98         # share of variance that `auto` must keep (paper: 98% -> 3 of 6)
  fun: logcosh           # logcosh | exp | cube | sigmoid (the paper's g, with its correct derivative)
  max_iter: 1000
  tol: 0.000001

distill:           # Eq. 8-9: independent-skill network by Gaussian KL
  hidden_sizes: [256, 256]  # with L = 20: test KL 1.76, nMSE 0.057 (3x256 at L = 40: 1.53, 0.064, 2.5x the time)
  epochs: 100
  batch_size: 86         # samples a step: (state, skill) pairs, or with per_skill_head states with all their skills
                         # (86 states x 3 skills = 258 pairs, the pairs a step of the one-head 256)
  lr: 0.001
  val_fraction: 0.1      # share of S~'s trajectories held out for validation: it picks the epoch (Fig. 6)
  test_fraction: 0.1     # share of S~'s trajectories held out for test: reported (reports/distill.json), never used to choose
  per_skill_head: true   # true: a shared body on the observation and one output layer per independent skill
  sigma_floor: 0.0       # floor of the target std, a fraction of each skill's scale (0: off)

transfer:          # Sec. 5-6: IST, PST, PSS and SAC on the target envs (Table 1, Fig. 7)
  env: hch               # hch | hca | hcu | all   (each family has three Table 1 levels, below)
  methods: [ist, pst, pss, sac]  # also: ist_published (IST composing the authors' published independent skills,
                         # with pretrain.source: authors) and bias (IST with every skill action 0: clip(b) on all joints)
  seeds: [0]             # one training run per seed and level (paper: several)
  episodes: 20           # training episodes per run (paper: 1000; the study: 150). 20 keeps `dvc repro` under an hour
                         # on this CPU (no AMX): 40 would take an estimated 90 min (README)
  steps: null            # or the most env steps a run takes: it ends at that or its episodes, whichever is first,
                         # its rate over the episodes it finished (a budget for a body that falls: study/walker2d)
  eval_episodes: 5       # deterministic episodes of the final policy (beyond the paper)
  max_steps: {ist: 500, pst: 500, pss: 1000, sac: 500}  # episode cap per method (the authors' code);
                         # one integer sets all. ist_published and bias take ist's unless named here.
                         # A run's budget is episodes x its cap env steps
  hidden_sizes: [256, 256]
  lr: 0.001              # policy, Q and temperature learning rate (authors' code)
  gamma: 0.99
  tau: 0.02
  batch_size: 256
  buffer_size: 100000
  learning_starts: 256   # one update a step after this many samples (authors' code)
  alpha: auto            # SAC temperature: auto (target entropy -|A|) or a fixed float
  dtype: float32         # float32 | bfloat16 (autocast of the update's matrix products). bf16 is 1.45x faster end to end
                         # on CPUs with AMX but about 3x slower where it is emulated (this project's CPU now: README)
  skill_obs: terrain     # terrain | world: the skills' torso height above the ground beneath it (terrain, as on the
                         # flat ground they learned on; a deviation, README) or in world terms (the authors')
  input_clip: 5.0        # every skill method's inputs clipped to the key states' mean +- input_clip std (.inf: off)
  checkpoint_every: 5000
  shards: 1              # populations each method's levels x seeds are split into (contiguous, as even as possible;
                         # at most one a run). Tracked: members trained apart round differently. README, "Running on a cluster"
  threads: 2             # torch threads every shard trains with, on either executor (tracked: float sums round
                         # differently with the thread count). 2 keeps the default local run (one shard, shards run one
                         # after another) on both cores of a 2-core CPU; 1 is for shards side by side (Ray, or two study
                         # units at once): 2 shards x 1 thread ran 1.12x one shard x 2 threads without AMX, 1.16x with it
  gifs: true             # Fig. 8: GIF and frame strip of the final IST policy per level

executor:          # where the transfer shards run. Not a stage param: it changes no result (threads: transfer.threads)
  kind: local            # local: one shard after another in the stage's process | ray: each shard a Ray task
  address: null          # ray only. null: start a fresh local Ray on this machine | auto: join the cluster started
                         # here by `ray start` | HOST:PORT: join that cluster's head
  num_cpus: auto         # ray only: CPUs Ray reserves for each shard's task (auto: transfer.threads). It never changes
                         # the threads a shard trains with, so it never changes a result
  object_store_memory: null  # bytes, for a local Ray only (null: Ray's default, 30 % of RAM); at least 78643200
  retries: 2             # ray: times a shard whose task was lost (a node died) is resubmitted, from its last checkpoint
  checkpoint_seconds: 60 # ray: the least seconds between two checkpoints a task sends back (0: every one written)

envs:              # Table 1 levels: the geometry of each target family
  hch: {levels: [{d: 2.2, h: 0.3}, {d: 3.2, h: 0.3}, {d: 3.2, h: 0.35}]}   # finish line d, hurdle height h (m)
  hca: {levels: [{u: 8.0}, {u: 13.76}, {u: 19.5}]}                       # ramp slope u (degrees)
  hcu: {levels: [{h: 0.25}, {h: 0.3}, {h: 0.35}]}                       # step height h (m)
  walker2d:        # body: walker2d's own levels, the same families and geometry keys (docs/environments.md)
    hch: {levels: [{d: 2.2, h: 0.1}, {d: 2.2, h: 0.2}, {d: 3.2, h: 0.2}]}
    hca: {levels: [{u: 8.0}, {u: 13.76}, {u: 19.5}]}
    hcu: {levels: [{h: 0.05}, {h: 0.1}, {h: 0.15}]}
