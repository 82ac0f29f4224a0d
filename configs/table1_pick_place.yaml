# Table I + Fig. 5C on Fetch pick-and-place: safari-experiment --config_path=configs/table1_pick_place.yaml
# N = 20 demos per method (10 shared passive, 2 of them held out for calibration, + 10 per method):
# passive BC succeeds ~30 % at N = 20 from perturbed starts (docs/results/active_gates, method.md).
# The gate's policy is retrained after every 2 new demos for 2000 steps (the final policies: 3000), so
# that a seed with every method fits ~5 min of one core.
# al_restart (the gate picks the instance, the expert demonstrates it from its start) was added after
# two tuning seeds (docs/results/table1_tune/al_restart_pick_place); its seeds ran after the others.
experiment: table1
env:
  type: safari_fetch_pick_place
  perturb_steps: 10
# pl_retrain (pl's demos, its final policy trained from another seed) is the noise floor of every paired
# comparison in the table; it was added after the other methods had run.
methods: [pl, dart, zero, al, al_grace5, random, oracle, al_restart, pl_retrain]
n_demos: 20
initial_demos: 10
n_heldout: 2
retrain_every: 2
train_steps: 2000
final_train_steps: 3000
n_seeds: 20
n_test: 50
# The table was made before --policy.state_std_floor (default 0.05 since) and
# --policy.calibration_outlier_std (default 100 since) existed: it pins the 0 that reproduces it.
policy:
  device: cpu
  state_std_floor: 0.0
  calibration_outlier_std: 0.0
