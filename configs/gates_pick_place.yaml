# Where does each gate ask, and how fast does it record? (docs/results/active_gates/safari_fetch_pick_place/)
#   safari-experiment --config_path=configs/gates_pick_place.yaml
study: gates
env:
  type: safari_fetch_pick_place
  perturb_steps: 10
initial_demos: 10
active_demos: 10
retrain_every: 1
