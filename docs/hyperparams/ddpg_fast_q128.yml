# ddpg_fast.yml with a 128x128 critic (2026-12-17:
# docs/experiments.md#2026-12-17-pitch-a-smaller-critic-tried-for-the-3-minute-target)
rlpilot/Pitch-v0:
  algo: ddpg
  policy: MlpPolicy
  n_timesteps: 200000
  n_envs: 8
  seed: 0
  learning_rate: 0.0006569046091038628
  gamma: 0.9646269021813685
  batch_size: 512
  buffer_size: 300000
  learning_starts: 2000
  train_freq: 1
  gradient_steps: 4
  tau: 0.01262688484956153
  noise_type: normal
  noise_std: 0.17368727173205029
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], qf=[128, 128]))"
  env_kwargs: {reward: 'abs_err:0.533863,quad_q:0.00172993,action_sq:0.0881104,action_change:0.0501806,inside@0.1:0.847837,inside@0.02:0.115162'}
  preset: default
  task: default
  lr_final_fraction: 1.0
  action_noise_final: null
  caps_lambda_t: 0.1063530275883634
  caps_lambda_s: 0.372471363481204
  caps_sigma_s: 0.05
  policy_delay: 0
  ema_steps: 5000
  eval_every: 2500
  torch_threads: 1
