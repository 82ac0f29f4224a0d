# Fig. 5A on Fetch pick-and-place: success vs the share gamma of the N demos asked for by the robot; gamma = 0
# is PL (docs/results/fig5a/; history: docs/config_history.md).
#   safari-experiment --config_path=configs/fig5a_pick_place.yaml --workers=2
experiment: fig5a
env:
  type: safari_fetch_pick_place
  perturb_steps: 10
gammas: [0.0, 0.25, 0.5, 0.75, 0.9]
# The gate's reference pools the held-out demo's frames with those the acting checkpoint solved without asking
# (--active.solved_reference_pool): on tuning seeds whose held-out goal lies above every training goal it
# completed the phase where today's held-out reference stalled (seed 32: 6 of 15 demos after 300 tries), success
# otherwise within seed noise (docs/calibration.md). The figure with the held-out reference alone (seed 0):
# docs/results/fig5a/axis_floor_seed0/ (--gamma_method=al).
gamma_method: al_solved_pool
n_demos: 20
n_heldout: 1
initial_demos: 10
retrain_every: 2
train_steps: 2000
final_train_steps: 3000
n_seeds: 13
n_test: 50
policy:
  device: cpu  # today's calibration defaults (std floor 0.05, outlier 100): the figure made before them, with
  # plain mean/std, is docs/results/fig5a/plain_mean_std/ (--policy.state_std_floor=0.0 --policy.calibration_outlier_std=0.0)
