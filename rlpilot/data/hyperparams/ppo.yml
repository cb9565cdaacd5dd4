# rlpilot's default ppo preset (rl-zoo3 format): rlpilot train --hyperparams rlpilot/data/hyperparams/ppo.yml
# pitch: the elevator (rlpilot train --model pitch)
rlpilot/Pitch-v0:
  algo: ppo
  policy: MlpPolicy
  n_timesteps: 1000000
  n_envs: 16
  seed: 0
  learning_rate: 0.0003
  gamma: 0.98
  batch_size: 512
  n_steps: 256
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[256, 256]))"
  env_kwargs: {}
  preset: default
  task: default
  lr_final_fraction: 1.0
  eval_every: 5000
  eval_workers: 0
  torch_threads: 1
  log_std_init: 0.0
  use_sde: false
  sde_sample_freq: -1

# elevator and throttle (rlpilot train --model longitudinal)
rlpilot/Longitudinal-v0:
  algo: ppo
  policy: MlpPolicy
  n_timesteps: 2000000
  n_envs: 16
  seed: 0
  learning_rate: 0.0003
  gamma: 0.98
  batch_size: 512
  n_steps: 256
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[256, 256]))"
  env_kwargs: {}
  preset: default
  task: train
  lr_final_fraction: 1.0
  eval_every: 20000
  eval_workers: 0
  torch_threads: 1
  log_std_init: 0.0
  use_sde: false
  sde_sample_freq: -1
