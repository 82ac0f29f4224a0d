# Table II analog, Sawyer push from the 32x32 camera: N = 50 demos, gamma in {0, 0.5, 0.8} (0 / 25 / 40 of
# them asked for by the robot), the same 25 test starts for every gamma within a seed, each seed its own.
#   safari-train-encoder --env.type=safari_sawyer_push_vision --num_frames=8000 --output_dir=docs/results/table2/encoder
#   safari-experiment --config_path=configs/table2_push_vision.yaml
#
# The gate, chosen on a tuning seed (docs/results/table2_tune/, gamma 0.8, the image-free defaults):
# - u_thr 0.9 (0.6 x the default 1.5): at 1.5 the gate missed every failure that never asked (their episode-max
#   u reached 0.68-0.97 of the threshold; AUROC 0.99), so it asked late (median step 74 of 100). At 0.6 x it
#   would have caught 96 % of those failures and interrupted none of the solved episodes.
# - gamma_method al_restart: when the robot asks, the expert demonstrates that instance from its start. With
#   takeovers (the paper's, gamma_method: al) 51 of 54 takeovers failed: the scripted pusher could not recover
#   from where the policy had driven the puck, even at steps 17-40. The first attempt with takeovers and
#   u_thr 1.5 is in docs/results/table2/u_thr1.5_first_attempt/.
experiment: fig5a
env:
  type: safari_sawyer_push_vision
  perturb_steps: 10
policy:
  vision_encoder_path: docs/results/table2/encoder
  u_thr: 0.9
  # The table was made before --policy.state_std_floor (default 0.05 since) and
  # --policy.calibration_outlier_std (default 100 since) existed: it pins the 0 that reproduces it.
  state_std_floor: 0.0
  calibration_outlier_std: 0.0
gammas: [0.0, 0.5, 0.8]
gamma_method: al_restart
n_demos: 50
n_heldout: 2
initial_demos: 10
retrain_every: 5
train_steps: 2000
final_train_steps: 3000
n_seeds: 5
n_test: 25
output_dir: docs/results/table2/safari_sawyer_push_vision
