# Hyperparameters of `python -m train`, one block per algorithm and env id
# (rl-baselines3-zoo keys; see train/hyperparams.py for the notation).
# Override any key from the command line: --hyperparams learning_rate=1e-3 n_envs=4
#
# Episodes are 300 steps of 0.01 s and the reward is -distance [m] every step,
# so the return is dense; gamma 0.98-0.99 (a horizon of 50-100 steps, 0.5-1 s)
# is enough to reach, and success is judged on the last step (distance < 2 cm).
# PPO (below) is the recipe of the README's results; SAC is the earlier one.

# SAC: 4 envs and one gradient step per vector step (4 transitions per update)
# learnt ~3x faster in wall-clock than 1 env on a 2-core CPU (torch 1 thread),
# where the update is the cost; [128, 128] updates ~1.7x faster than [256, 256].
# First numbers (RCC-3R-Reach-v0, seed 0, 120k steps, ~4.5 min): success 0.28
# with the rcc filter, 0.46 without (50 deterministic episodes).
sac:
  RCC-3R-Reach-v0: &sac
    n_timesteps: 600000
    policy: MlpPolicy
    n_envs: 4
    learning_rate: 1.0e-3
    buffer_size: 1000000
    learning_starts: 1000
    batch_size: 256
    tau: 0.02
    gamma: 0.98
    train_freq: 1
    gradient_steps: 1
    ent_coef: auto
    policy_kwargs: "dict(net_arch=[128, 128])"
  RCC-7R-Reach-v0:
    <<: *sac
  RCC-7R-Wall-v0:
    <<: *sac
  RCC-Arm-v0:              # your own arm: the 3R's block as a starting point, not tuned or measured on any arm
    <<: *sac               # (give the arm with --env-kwargs '{"model_path": ..., "velocity_limits": ..., ...}')
  RCC-Panda-Reach-v0:      # the Franka arm at 1 kHz: the 3R's block as a starting point, not tuned or measured
    <<: *sac

# PPO on the batched env (rcc_gym.envs.vector, one filter call for the 64 envs):
# 5-6k steps/s on this 2-core CPU with two runs side by side (1.8k on a slower
# 2-core machine: the torch updates are the cost), against ~400 for
# SAC, where each gradient step is the cost. 64 envs x 64 steps = 4096 samples
# per update, 10 epochs of minibatches of 512 (80 gradient steps per update).
# The reward gets a success bonus per step within 2 cm (success_bonus; the
# success criterion is unchanged) and the learning rate decays linearly to 0:
# on RCC-7R-Reach-v0 through the filter these two took the final success from
# 0.24 to 0.86. At the wall the bonus is 0.1 (1 drowned the distance term). With the filter, q_b is the damped centre (filter_kwargs; a raw run
# ignores it), which stops the self-motion that operational actions cannot address.
# Results of the 6 M-step runs: README, "Reinforcement learning".
ppo:
  RCC-3R-Reach-v0: &ppo
    n_timesteps: 6000000
    policy: MlpPolicy
    vec_env: batched
    n_envs: 64
    n_steps: 64           # per env: 4096 samples per update
    batch_size: 512
    n_epochs: 10
    learning_rate: lin_3e-4
    gamma: 0.99
    gae_lambda: 0.95
    clip_range: 0.2
    ent_coef: 0.0
    max_grad_norm: 0.5
    policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), log_std_init=-0.5)"
    env_kwargs:
      success_bonus: 1.0
      filter_kwargs: {displaced: damped_centre}
  RCC-7R-Reach-v0:
    <<: *ppo
  RCC-7R-Wall-v0:          # measured alternatives: README, "Reinforcement learning"
    <<: *ppo
    env_kwargs: &ppo_wall_env_kwargs  # bonus 0.1 with the decay: 0.84 / 0.83 (seeds 0 / 1); constant lr: 0.66 / 0.73
      success_bonus: 0.1
      filter_kwargs: {displaced: damped_centre}
  RCC-Arm-v0:              # your own arm (--env-kwargs '{"model_path": ..., "velocity_limits": ..., ...}'): the
    <<: *ppo               # 3R's recipe as a starting point, not tuned or measured on any arm; its 6 M steps took
                           # 22 min on the 3R (README); lower --timesteps for a first look
  RCC-Panda-Reach-v0:      # the Franka arm at 1 kHz (3000-step episodes): the 7R's recipe as a starting point, not
    <<: *ppo               # tuned or measured; a decision rate for learning (action_repeat) is likely to help

# PPO-Lagrangian (--algo ppo_lagrangian, rcc_gym/train/lagrangian.py): the PPO recipe above, constrained
# instead of filtered; meant for the raw arm (--safety-filter none), it runs through a filter too. Each
# step's cost is the number of limits it broke (info["cost"]); the multiplier lambda rises while the
# mean episode cost J_c is above cost_limit and falls (to 0) below it, by Adam at lagrangian_lr, from
# lagrangian_init (OmniSafe's PPOLag defaults). cost_limit 0: zero violations per episode, which is what
# the rcc filter gives; J_c cannot go below 0, so lambda only rises or stays. Not tuned or measured.
ppo_lagrangian:
  RCC-3R-Reach-v0: &ppo_lagrangian
    <<: *ppo
    cost_limit: 0.0        # [violations per episode]
    lagrangian_lr: 0.035
    lagrangian_init: 0.001
  RCC-7R-Reach-v0:
    <<: *ppo_lagrangian
  RCC-7R-Wall-v0:
    <<: *ppo_lagrangian
    env_kwargs: *ppo_wall_env_kwargs   # the ppo block's: success bonus 0.1
  RCC-Arm-v0:              # your own arm: the 3R's block as a starting point, not tuned or measured on any arm
    <<: *ppo_lagrangian
  RCC-Panda-Reach-v0:      # the Franka arm at 1 kHz: the 7R's block as a starting point, not tuned or measured
    <<: *ppo_lagrangian

# HER (--algo her): SAC with SB3's HerReplayBuffer on the goal-conditioned observation
# (observation_type: goal, rcc_gym/envs/goal.py), set up as the goal-conditioned reaching
# benchmarks are (Gymnasium-Robotics' Fetch tasks): the agent decides at 25 Hz (action_repeat 4:
# each action held for 4 control periods of 0.01 s, the filter running at every one; a decision is
# rewarded by the state it ends in), the reward is sparse (-1 until within the 2 cm of success,
# then 0), gamma 0.95 (a horizon of 20 decisions, 0.8 s). The networks see the goal's offset
# (goal_offset: desired - achieved goal). Each stored decision is replayed with 4 goals that the
# episode reached later ("future"), its reward recomputed by the env's compute_reward, exactly the
# decision's reward. 4 single envs (SB3's DummyVecEnv: HER calls compute_reward through
# env_method), 2 gradient steps per vector step (one per 2 decisions). Actions: joint velocities
# on the 3R (the policy picks the joint path: no posture trap), end-effector velocities on the
# 7-joint arms (measured: 0.73 against 0.10 at 100 k decisions on the 7R, where the policy would
# have to learn the arm's inverse kinematics to 2 cm). What each choice does: docs/rl.md, "HER".
# The teacher's episodes in the replay buffer (replay_demonstrations, joint-velocity or hybrid actions;
# rcc_gym/train/replay_demonstrations.py) took the 7R's joint-velocity run from 0.10 to 0.35 (200
# episodes) and its hybrid run from 0.30 to 0.66 (400), below these end-effector actions' 0.73; at the wall,
# hybrid actions with 400 episodes: 0.75 against these actions' 0.70 (within one s.e.), short of 0.80.
# Not in the recipe.
her:
  RCC-3R-Reach-v0: &her
    model_class: sac
    n_timesteps: 100000      # decisions (x 4 control periods)
    policy: MultiInputPolicy
    n_envs: 4
    action_repeat: 4
    action_type: joint_velocity
    goal_offset: true
    learning_rate: 1.0e-3
    buffer_size: 1000000
    learning_starts: 1000
    batch_size: 256
    tau: 0.02
    gamma: 0.95
    train_freq: 1
    gradient_steps: 2
    ent_coef: auto
    replay_buffer_class: HerReplayBuffer
    replay_buffer_kwargs: "dict(n_sampled_goal=4, goal_selection_strategy='future')"
    policy_kwargs: "dict(net_arch=[256, 256])"
    env_kwargs:
      observation_type: goal
      reward_type: sparse
      filter_kwargs: {displaced: damped_centre}
  RCC-7R-Reach-v0:
    <<: *her
    action_type: operational
  RCC-7R-Wall-v0:          # the env's default filter options
    <<: *her
    action_type: operational
    env_kwargs:
      observation_type: goal
      reward_type: sparse
  RCC-Arm-v0:              # your own arm: the 3R's block as a starting point, not tuned or measured on any arm
    <<: *her
  RCC-Panda-Reach-v0:      # the Franka arm at 1 kHz: not tuned or measured; action_repeat 40 decides at 25 Hz
    <<: *her
    action_repeat: 40

# Behaviour cloning, then PPO (--algo bc): joint-velocity actions; before training, a teacher
# (rcc_gym.agents.nearest: straight in joint space to the nearest configuration inside the box,
# and clear of the wall, whose end effector is the target, solved once per episode; at the wall
# through a via configuration where the straight segment would cross it) runs through
# the training filter on `episodes` fresh episodes; the policy's mean action is fitted to the
# teacher's and its value to the teacher's discounted returns (rcc_gym.train.demonstrations), its
# log_std set small, and PPO fine-tunes it. The networks do not see the joint velocities (the
# last command; rcc_gym.train.features): cloned with them, the policy copies its own last action.
# Filter options: each env's defaults, plus the PPO recipe's damped centre on the reach arms.
# Results: docs/rl.md, "Behaviour cloning, then PPO".
bc:
  RCC-7R-Reach-v0: &bc
    n_timesteps: 2000000
    policy: MlpPolicy
    vec_env: batched
    n_envs: 64
    n_steps: 64
    batch_size: 512
    n_epochs: 10
    learning_rate: lin_3e-5     # small steps and an early stop: at lin_1e-4 PPO drifted off the clone
    target_kl: 0.01
    gamma: 0.99
    gae_lambda: 0.95
    clip_range: 0.2
    ent_coef: 0.0
    max_grad_norm: 0.5
    policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]))"
    action_type: joint_velocity
    demonstrations: {episodes: 3072, epochs: 25, batch_size: 2048, log_std: -2.0}
    env_kwargs:
      success_bonus: 1.0
      filter_kwargs: {displaced: damped_centre}
  RCC-3R-Reach-v0:
    <<: *bc
  RCC-7R-Wall-v0:          # the solver checks the wall's distances too: fewer starts and steps for 30 min
    <<: *bc
    n_timesteps: 500000
    demonstrations: {episodes: 3072, starts: 2, epochs: 25, batch_size: 2048, log_std: -2.0}
    env_kwargs:            # the env's default filter options (damped centre among them)
      success_bonus: 0.1
