# The longitudinal DDPG's second phase (docs/training.md, "Runs", v5 polish): the default
# preset resumed from its checkpoint at a third of the learning rate and half the
# exploration noise, so that the evaluations stop swinging around the bar:
#   rlpilot train --model longitudinal --algo ddpg --seed N --resume \
#     --hyperparams docs/hyperparams/ddpg_longitudinal_polish.yml --timesteps 800000 \
#     --out runs/lN/ddpg_longitudinal.pt --run-dir runs/lN
rlpilot/Longitudinal-v0:
  algo: ddpg
  learning_rate: 0.0003
  noise_type: normal
  noise_std: 0.1
