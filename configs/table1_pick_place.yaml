# Table I + Fig. 5C on Fetch pick-and-place (docs/results/table1/safari_fetch_pick_place/; how each setting
# was chosen: docs/config_history.md).
#   safari-experiment --config_path=configs/table1_pick_place.yaml --workers=2
experiment: table1
env:
  type: safari_fetch_pick_place
  perturb_steps: 10  # test and active episodes start after 10 random actions
# pl_retrain: pl's demos, its final policy trained from another seed (the noise floor of every paired comparison)
methods: [pl, dart, zero, al, al_grace5, random, oracle, al_restart, pl_retrain]
n_demos: 20  # passive BC ~30 % here from perturbed starts: the informative band (docs/results/active_gates/)
initial_demos: 10  # shared passive demos, the last n_heldout of them calibrate the gate
n_heldout: 2
retrain_every: 2  # the gate's policy, retrained every 2 new demos for train_steps
train_steps: 2000
final_train_steps: 3000
n_seeds: 20
n_test: 50
policy:
  device: cpu
  state_std_floor: 0.0  # pins the settings the table was made with (before these defaults existed)
  calibration_outlier_std: 0.0
