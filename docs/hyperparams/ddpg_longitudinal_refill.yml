# A fine-tuning phase of a longitudinal DDPG run whose replay buffer was set aside (its
# observations were of another layout): `rlpilot train --model longitudinal --resume
# --hyperparams docs/hyperparams/ddpg_longitudinal_refill.yml ...` lets the actor refill the
# buffer for 250 000 steps (most of its 300 000) before the next update (rl/train.py: a
# resume without a buffer collects learning_starts steps first; collecting alone runs at
# about 1300 steps/s). Everything else is the default preset's. Tried once (2026-12-17), from the
# run of the v5 file shipped that day, at 400k, with `observation={layout: long_rel}`: the pitch loop
# was lost within 30k steps of learning
# (docs/experiments.md#2026-12-17-longitudinal-the-estimated-trim-observation-long_rel-tried-for-the-off-nominal-bar).
rlpilot/Longitudinal-v0:
  algo: ddpg
  learning_starts: 250000
