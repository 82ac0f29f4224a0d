# Faults at test time (sensor noise, dropped frames, pushes, ...): does u rise, does the stop engage?
#   safari-experiment --config_path=configs/faults_pick_place.yaml   (docs/results/faults/)
study: faults
env:
  perturb_steps: 0
n_seeds: 3
n_demos: 30
