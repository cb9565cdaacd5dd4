# The default DDPG preset tuned by `rlpilot tune --algo ddpg --study envelope-v1 --storage sqlite:///runs/tune.db --trials 20 --timesteps 50000 --eval-every 2500`
# (trial 9 of 20, 2026-12-15: docs/experiments.md#2026-12-15-pitch-the-20-trial-rlpilot-tune-study), with the default
# budget of 200 000 steps. `python tools/bench_train.py --to-bar --hyperparams rlpilot/data/hyperparams/ddpg_fast.yml`
# trains it to the whole-envelope quality bar, seed 0, on the 2-core x86-64 development machine: 4.9 min (57 504 steps)
# beside the default preset's 13.4 min (189 000 steps) in the same run, with SB3's own update (2026-12-15:
# docs/experiments.md#2026-12-15-pitch-the-tuned-preset-against-the-default-to-the-whole-envelope-bar); 9.2 min
# (96 000 steps) with the fused update (rl/fused_update.py, the same update to rounding; 2026-12-18:
# docs/experiments.md#2026-12-18-pitch-the-fused-update-and-the-batched-evaluation-to-the-whole-envelope-bar):
# a run to the bar is one draw from a wide spread.
# rlpilot train --hyperparams rlpilot/data/hyperparams/ddpg_fast.yml --stop-at-bar --out policies/fast.safetensors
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
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], qf=[256, 256]))"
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
  eval_every: 1000
  torch_threads: 1
