# ddpg_fast_gs2.yml with the learning rate decayed linearly to 0.2 of its start over the 150 000-step
# budget (2026-12-18: seeds 1 and 2 met the bar with it, where without the decay they had not by 102 504 steps:
# docs/experiments.md#2026-12-18-pitch-a-decaying-learning-rate-ddpg_fast_gs2_lryml-seeds-0-2); measure with
#   rlpilot train --hyperparams docs/hyperparams/ddpg_fast_gs2_lr.yml --stop-at-bar --seed S --out runs/x.safetensors
rlpilot/Pitch-v0:
  algo: ddpg
  policy: MlpPolicy
  n_timesteps: 150000
  n_envs: 8
  seed: 0
  learning_rate: 0.0006569046091038628
  gamma: 0.9646269021813685
  batch_size: 512
  buffer_size: 300000
  learning_starts: 2000
  train_freq: 1
  gradient_steps: 2
  tau: 0.01262688484956153
  noise_type: normal
  noise_std: 0.17368727173205029
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], qf=[256, 256]))"
  env_kwargs: {reward: 'abs_err:0.533863,quad_q:0.00172993,action_sq:0.0881104,action_change:0.0501806,inside@0.1:0.847837,inside@0.02:0.115162'}
  preset: default
  task: default
  lr_final_fraction: 0.2
  action_noise_final: null
  caps_lambda_t: 0.1063530275883634
  caps_lambda_s: 0.372471363481204
  caps_sigma_s: 0.05
  policy_delay: 0
  ema_steps: 5000
  eval_every: 1000
  torch_threads: 1
