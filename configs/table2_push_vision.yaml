# Table II analog, Sawyer push from the 32x32 camera: N = 50 demos, gamma in {0, 0.5, 0.8} (0 / 25 / 40 of
# them asked for by the robot), the same 25 test starts for every gamma within a seed, each seed its own.
#   safari-train-encoder --env.type=safari_sawyer_push_vision --num_frames=8000 --output_dir=docs/results/table2/encoder
#   safari-experiment --config_path=configs/table2_push_vision.yaml
experiment: fig5a
env:
  type: safari_sawyer_push_vision
  perturb_steps: 10
policy:
  vision_encoder_path: docs/results/table2/encoder
gammas: [0.0, 0.5, 0.8]
n_demos: 50
n_heldout: 2
initial_demos: 10
retrain_every: 5
train_steps: 2000
final_train_steps: 3000
n_seeds: 5
n_test: 25
output_dir: docs/results/table2/safari_sawyer_push_vision
