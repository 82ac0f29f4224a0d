# Hybrid acting (eq. 1) against BC on the same networks, across planner variants (docs/results/hybrid/).
#   safari-experiment --config_path=configs/hybrid_pick_place.yaml                      # choose: starts 2000+
#   safari-experiment --config_path=configs/hybrid_pick_place.yaml --phase=test --n_seeds=10 \
#       '--variants=[residual_traj_b0.2_trust,gradient_residual_traj_b0.2_trust,shoot32_residual_traj_b0.2_trust]'
study: hybrid
env:
  type: safari_fetch_pick_place
  perturb_steps: 10
phase: tune
n_seeds: 5
n_demos: 20
