# Every knob of the pipeline. Grouped by stage; each stage tracks its own group(s) in dvc.yaml.
# Change one with `dvc exp run -S group.key=value`; compare runs with `dvc metrics diff` / `dvc exp show`.
# Defaults are sized so that `dvc repro` finishes in under an hour on a 2-core CPU; the paper's
# scale is given beside each key where it differs (the README has the single command for it).

seed: 0            # master seed: every stage derives its generators from it
device: auto       # auto | cpu | cuda   (auto = cuda when a GPU is visible)
compile: true      # torch.compile the SAC update (faster; the same numbers as eager up to float rounding)

pretrain:          # DIAYN on the source env hc (paper Sec. 3, Eq. 1-2)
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

collect:           # Eq. 3-4: key states S~ and primitive actions A_z
  L: 5                   # trajectories per skill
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
  hidden_sizes: [256, 256]
  epochs: 100
  batch_size: 256
  lr: 0.001
  val_fraction: 0.1      # share of S~ held out for the validation curve (Fig. 6)
  input_clip: 5.0        # > 0: the skill network clips its standardised inputs to +-input_clip standard deviations (.inf: off)

transfer:          # Sec. 5-6: IST, PST, PSS and SAC on the target envs (Table 1, Fig. 7)
  env: hch               # hch | hca | hcu | all   (each family has three Table 1 levels, below)
  methods: [ist, pst, pss, sac]
  seeds: [0]             # one training run per seed and level (paper: several)
  episodes: 40           # training episodes per run (paper: 1000)
  eval_episodes: 5       # deterministic episodes of the final policy (beyond the paper)
  max_steps: {ist: 500, pst: 500, pss: 1000, sac: 500}  # episode cap per method (the authors' code);
                         # one integer sets all four. A run's budget is episodes x its cap env steps
  hidden_sizes: [256, 256]
  lr: 0.001              # policy, Q and temperature learning rate (authors' code)
  gamma: 0.99
  tau: 0.02
  batch_size: 256
  buffer_size: 100000
  learning_starts: 256   # one update a step after this many samples (authors' code)
  alpha: auto            # SAC temperature: auto (target entropy -|A|) or a fixed float
  dtype: bfloat16        # float32 | bfloat16 (autocast of the update's matrix products; same results within seed noise, README)
  checkpoint_every: 5000
  gifs: true             # Fig. 8: GIF and frame strip of the final IST policy per level

envs:              # Table 1 levels: the geometry of each target family
  hch: {levels: [{d: 2.2, h: 0.3}, {d: 3.2, h: 0.3}, {d: 3.2, h: 0.35}]}   # finish line d, hurdle height h (m)
  hca: {levels: [{u: 8.0}, {u: 13.76}, {u: 19.5}]}                       # ramp slope u (degrees)
  hcu: {levels: [{h: 0.25}, {h: 0.3}, {h: 0.35}]}                       # step height h (m)
