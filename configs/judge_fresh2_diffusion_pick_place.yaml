# Issue #41's second fresh test with a LeRobot diffusion policy acting on pick-place
# (docs/results/judge_fresh2/diffusion/safari_fetch_pick_place/): seeds 20-29 as the ACT's second fresh test (their
# own demos, test starts in the second reserved block, validation starts 4000..4499), the band split, and the
# diffusion's own action-side peer: chunk_spread over 8 chunks sampled each step (FIPER's action key; DDIM's
# samples differ by their initial noise). Reported against the judge and stop rule chosen on judge_fresh2's tuning
# seeds (docs/results/judge_fresh2_tune/choice.json, committed before any of these seeds ran); the diffusion policy
# as configs/judge_fresh_diffusion_pick_place.yaml:
#   safari-experiment --config_path=configs/judge_fresh2_diffusion_pick_place.yaml
study: judge
results_name: judge_fresh2
band_split: true
output_dir: docs/results/judge_fresh2/diffusion/safari_fetch_pick_place
choice_path: docs/results/judge_fresh2_tune/choice.json
work_dir: outputs/judge_fresh2_diffusion
spread_samples: 8
env:
  type: safari_fetch_pick_place
  perturb_steps: 10
  obs_layout: split
first_seed: 20
n_seeds: 10
lerobot_eval_seeds: []
actor_type: diffusion
actor_steps: 4000
actor_batch_size: 32
actor_fields:
  n_obs_steps: 2
  horizon: 16
  n_action_steps: 8
  drop_n_last_frames: 7  # horizon - n_action_steps - n_obs_steps + 1
  down_dims: [64, 128, 256]
  noise_scheduler_type: DDIM
  num_train_timesteps: 100
  num_inference_steps: 10
  optimizer_lr: 0.0003
  normalization_mapping: {VISUAL: MEAN_STD, STATE: MIN_MAX, ENV: MIN_MAX, ACTION: MIN_MAX}
