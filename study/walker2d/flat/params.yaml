# The params `ist study flat` trains SAC with on Walker2d's flat ground (ist/study/flat.py): params.yaml's at
# commit 1bab445 with body: walker2d, every method's episode cap 1000 (Walker2d-v5's) and one torch thread.
seed: 0
device: auto
compile: true
body: walker2d
pretrain:
  source: diayn
  n_skills: 6
  steps: 400000
  milestones:
  - 50000
  - 100000
  - 200000
  - 300000
  episode_steps: 250
  hidden_sizes:
  - 256
  - 256
  disc_hidden_sizes:
  - 256
  - 256
  policy_lr: 0.0003
  q_lr: 0.0003
  disc_lr: 0.0003
  disc_features: x_velocity
  batch_size: 256
  buffer_size: 100000
  learning_starts: 5000
  gamma: 0.99
  tau: 0.005
  alpha: 0.1
  dtype: float32
  eval_episodes: 2
  checkpoint_every: 10000
  gifs: true
pretrain_walker2d:
  source: diayn
  n_skills: 6
  steps: 600000
  milestones:
  - 100000
  - 200000
  - 300000
  - 400000
  - 500000
  episode_steps: 250
  hidden_sizes:
  - 256
  - 256
  disc_hidden_sizes:
  - 256
  - 256
  policy_lr: 0.0003
  q_lr: 0.0003
  disc_lr: 0.0003
  disc_features: x_velocity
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
collect:
  L: 20
  T: 250
  K: 100
  sampling: skills
ica:
  n_components: 3
  variance: 0.98
  fun: logcosh
  max_iter: 1000
  tol: 1.0e-06
distill:
  hidden_sizes:
  - 256
  - 256
  epochs: 100
  batch_size: 86
  lr: 0.001
  val_fraction: 0.1
  test_fraction: 0.1
  per_skill_head: true
  sigma_floor: 0.0
transfer:
  env: hch
  methods:
  - ist
  - pst
  - pss
  - sac
  seeds:
  - 0
  episodes: 20
  eval_episodes: 5
  max_steps: 1000
  hidden_sizes:
  - 256
  - 256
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
executor:
  kind: local
  address: null
  num_cpus: auto
  object_store_memory: null
  retries: 2
  checkpoint_seconds: 60
envs:
  hch:
    levels:
    - d: 2.2
      h: 0.3
    - d: 3.2
      h: 0.3
    - d: 3.2
      h: 0.35
  hca:
    levels:
    - u: 8.0
    - u: 13.76
    - u: 19.5
  hcu:
    levels:
    - h: 0.25
    - h: 0.3
    - h: 0.35
  walker2d:
    hch:
      levels:
      - d: 2.2
        h: 0.1
      - d: 2.2
        h: 0.2
      - d: 3.2
        h: 0.2
    hca:
      levels:
      - u: 8.0
      - u: 13.76
      - u: 19.5
    hcu:
      levels:
      - h: 0.05
      - h: 0.1
      - h: 0.15
