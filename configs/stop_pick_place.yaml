# The stop, measured: the paper's factor threshold against the conformal one, for the quickstart's three
# calibrated policies on their own test starts (docs/results/stop/). Run safari-quickstart first.
#   safari-experiment --config_path=configs/stop_pick_place.yaml
study: stop
policies: [outputs/quickstart/policy_seed0, outputs/quickstart/policy_seed1, outputs/quickstart/policy_seed2]
env:
  perturb_steps: 10
n_validation: 50
n_test: 50
false_stop_rate: 0.1
output_dir: docs/results/stop
