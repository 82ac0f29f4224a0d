# Table I + Fig. 5C on Fetch pick-and-place: safari-experiment --config_path=configs/table1_pick_place.yaml
# N = 20 demos per method (10 shared passive, 2 of them held out for calibration, + 10 per method):
# passive BC succeeds ~30 % at N = 20 from perturbed starts (docs/results/active_gates, method.md).
experiment: table1
env:
  type: safari_fetch_pick_place
  perturb_steps: 10
methods: [pl, dart, zero, al, al_grace5, random, oracle]
n_demos: 20
initial_demos: 10
n_heldout: 2
retrain_every: 1
train_steps: 3000
final_train_steps: 3000
n_seeds: 20
n_test: 50
