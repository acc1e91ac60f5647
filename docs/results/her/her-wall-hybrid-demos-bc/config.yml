args:
  algo: her
  env: RCC-7R-Wall-v0
  safety_filter: rcc
  action_type: hybrid
  timesteps: null
  seed: 0
  out: runs/herdemo/wall-hy-bc
  n_envs: null
  eval_freq: 10000
  eval_episodes: 20
  final_eval_episodes: 100
  checkpoint_freq: null
  hyperparams:
  - 'replay_demonstrations={episodes: 400, bc_weight: 1.0}'
  env_kwargs: {}
  hyperparams_file: null
  device: auto
  threads: 1
  no_progress_bar: true
  overwrite: true
  verbose: 0
  backend: sb3
  env_runners: 0
  ray_address: null
hyperparams:
  model_class: sac
  n_timesteps: 100000
  policy: MultiInputPolicy
  n_envs: 4
  action_repeat: 4
  action_type: operational
  goal_offset: true
  learning_rate: 0.001
  buffer_size: 1000000
  learning_starts: 1000
  batch_size: 256
  tau: 0.02
  gamma: 0.95
  train_freq: 1
  gradient_steps: 2
  ent_coef: auto
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: dict(n_sampled_goal=4, goal_selection_strategy='future')
  policy_kwargs: dict(net_arch=[256, 256])
  env_kwargs:
    observation_type: goal
    reward_type: sparse
  replay_demonstrations:
    episodes: 400
    bc_weight: 1.0
