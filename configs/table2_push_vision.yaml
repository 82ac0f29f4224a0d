# Table II analog: Sawyer push from the 32x32 camera, N = 50 demos, the share gamma asked for by the robot
# (docs/results/table2/; how each setting was chosen: docs/config_history.md).
#   safari-train-encoder --env.type=safari_sawyer_push_vision --num_frames=8000 --output_dir=docs/results/table2/encoder
#   safari-experiment --config_path=configs/table2_push_vision.yaml --workers=2
experiment: fig5a
env:
  type: safari_sawyer_push_vision
  perturb_steps: 10
policy:
  vision_encoder_path: docs/results/table2/encoder
  u_thr: 0.9  # chosen on a tuning seed: 1.5 missed the silent failures (docs/results/table2_tune/)
  state_std_floor: 0.0  # pins the settings the table was made with (before these defaults existed)
  calibration_outlier_std: 0.0
gammas: [0.0, 0.5, 0.8]
gamma_method: al_restart  # takeovers failed on this task (docs/results/table2/u_thr1.5_first_attempt/)
n_demos: 50
n_heldout: 2
initial_demos: 10
retrain_every: 5
train_steps: 2000
final_train_steps: 3000
n_seeds: 5
n_test: 25
output_dir: docs/results/table2/safari_sawyer_push_vision
