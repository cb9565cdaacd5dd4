# rlpilot's default ddpg preset (rl-zoo3 format): rlpilot train --hyperparams rlpilot/data/hyperparams/ddpg.yml
# pitch: the elevator (rlpilot train --model pitch)
rlpilot/Pitch-v0:
  algo: ddpg
  policy: MlpPolicy
  n_timesteps: 200000
  n_envs: 8
  seed: 0
  learning_rate: 0.001
  gamma: 0.98
  batch_size: 256
  buffer_size: 300000
  learning_starts: 2000
  train_freq: 1
  gradient_steps: 4
  tau: 0.005
  noise_type: normal
  noise_std: 0.2
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], qf=[256, 256]))"
  env_kwargs: {}
  preset: default
  task: default
  lr_final_fraction: 1.0
  action_noise_final: null
  caps_lambda_t: 0.5
  caps_lambda_s: 0.5
  caps_sigma_s: 0.05
  ema_steps: 5000
  eval_every: 1000
  policy_delay: 0
  eval_workers: 0
  torch_threads: 1

# elevator and throttle (rlpilot train --model longitudinal)
rlpilot/Longitudinal-v0:
  algo: ddpg
  policy: MlpPolicy
  n_timesteps: 700000
  n_envs: 8
  seed: 0
  learning_rate: 0.001
  gamma: 0.98
  batch_size: 256
  buffer_size: 300000
  learning_starts: 2000
  train_freq: 1
  gradient_steps: 4
  tau: 0.005
  noise_type: normal
  noise_std: 0.2
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], qf=[256, 256]))"
  env_kwargs: {}
  preset: default
  task: train
  lr_final_fraction: 1.0
  action_noise_final: null
  caps_lambda_t: 0.5
  caps_lambda_s: 0.5
  caps_sigma_s: 0.05
  ema_steps: 5000
  eval_every: 5000
  policy_delay: 0
  eval_workers: 0
  torch_threads: 1

# aileron, elevator, throttle and rudder on JSBSim (rlpilot train --model 6dof)
rlpilot/Attitude-v0:
  algo: ddpg
  policy: MlpPolicy
  n_timesteps: 600000
  n_envs: 1
  seed: 0
  learning_rate: 0.001
  gamma: 0.99
  batch_size: 256
  buffer_size: 500000
  learning_starts: 2000
  train_freq: 1
  gradient_steps: 1
  tau: 0.005
  noise_type: normal
  noise_std: 0.1
  policy_kwargs: "dict(net_arch=dict(pi=[128, 128], qf=[128, 128]))"
  env_kwargs: {}
  preset: default
  task: default
  lr_final_fraction: 1.0
  action_noise_final: null
  caps_lambda_t: 0.5
  caps_lambda_s: 0.5
  caps_sigma_s: 0.05
  ema_steps: 10000
  eval_every: 25000
  policy_delay: 0
  eval_workers: 0
  torch_threads: 1
