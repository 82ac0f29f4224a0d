# Fig. 5A on Fetch pick-and-place: success vs the share gamma of the N demos asked for by the robot.
#   safari-experiment --config_path=configs/fig5a_pick_place.yaml
# gamma = 0 is N passive demos (PL); gamma > 0 starts from (1 - gamma) N passive demos (1 of them held out
# for calibration) and adds gamma N with SAFARI's uncertainty gate. Same seeds and test starts as Table I.
experiment: fig5a
env:
  type: safari_fetch_pick_place
  perturb_steps: 10
gammas: [0.0, 0.25, 0.5, 0.75, 0.9]
n_demos: 20
n_heldout: 1
initial_demos: 10
retrain_every: 2
train_steps: 2000
final_train_steps: 3000
n_seeds: 13
n_test: 50
# The figure was made before --policy.state_std_floor (default 0.05 since) and
# --policy.calibration_outlier_std (default 100 since) existed: it pins the 0 that reproduces it.
# The std-floor and miss-decay checks in docs/results/fig5a/ add --policy.state_std_floor=0.05 (their commands).
policy:
  device: cpu
  state_std_floor: 0.0
  calibration_outlier_std: 0.0
