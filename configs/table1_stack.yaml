# Table I + Fig. 5C on the Fetch 2-cube stack (docs/results/table1/safari_fetch_stack/; how each setting was
# chosen: docs/config_history.md).
#   safari-experiment --config_path=configs/table1_stack.yaml --workers=2
experiment: table1
env:
  type: safari_fetch_stack
  perturb_steps: 0  # nominal starts: passive BC solves 0-4 % from perturbed ones (docs/results/table1_tune/choose_n/)
# pl_retrain: the noise floor; al_pool: the budgeted gate (setting fixed on nut-peg before any stack run)
methods: [pl, dart, zero, al, al_restart, random, oracle, pl_retrain, al_pool]
n_demos: 80  # the best measured success per unit of cost on tuning seeds (docs/results/table1_tune/choose_n/safari_fetch_stack/)
initial_demos: 60
n_heldout: 2
retrain_every: 4
train_steps: 3000
final_train_steps: 30000
n_seeds: 12
n_test: 50
policy:
  device: cpu
  calibration_outlier_std: 0.0  # pins the setting the table's seeds were made with
  state_std_floor_axes: false  # likewise (made before the axis floor)
