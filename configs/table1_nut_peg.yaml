# Table I + Fig. 5C on Sawyer nut-onto-peg (docs/results/table1/safari_sawyer_nut_peg/; how each setting was
# chosen: docs/config_history.md).
#   safari-experiment --config_path=configs/table1_nut_peg.yaml --workers=2
experiment: table1
env:
  type: safari_sawyer_nut_peg
  perturb_steps: 10  # test and active episodes start after 10 random actions
# pl_retrain: pl's demos, its final policy trained from another seed (the noise floor of every paired comparison)
methods: [pl, dart, zero, al, al_grace5, random, oracle, al_restart, al_relabel, pl_retrain]
n_demos: 20  # passive BC 56 % at N = 20 on tuning seeds (docs/results/table1_tune/choose_n/safari_sawyer_nut_peg/)
initial_demos: 10
n_heldout: 2
retrain_every: 2
train_steps: 2000
final_train_steps: 3000
n_seeds: 12
n_test: 50
policy:
  device: cpu
  state_std_floor: 0.0  # pins the settings the table was made with (before these defaults existed)
  calibration_outlier_std: 0.0
