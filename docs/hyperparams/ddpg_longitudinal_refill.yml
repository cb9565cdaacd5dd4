# A fine-tuning phase of a longitudinal DDPG run whose replay buffer was set aside (its
# observations were of another layout): `rlpilot train --model longitudinal --resume
# --hyperparams docs/hyperparams/ddpg_longitudinal_refill.yml ...` lets the actor refill the
# buffer for 30 000 steps before the next update (rl/train.py: a resume without a buffer
# collects learning_starts steps first). Everything else is the default preset's.
rlpilot/Longitudinal-v0:
  algo: ddpg
  learning_starts: 30000
