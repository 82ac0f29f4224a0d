# Issue #41's fresh test of the judge with a LeRobot diffusion policy acting on pick-place (the policy FIPER and
# FAIL-Detect were built for; docs/results/judge_fresh/diffusion/safari_fetch_pick_place/): seeds 10-19 as the ACT's
# fresh test (their own demos, test and validation starts), every score and rule side by side, reported against
# the judge chosen on the ACT's tuning seeds (judge_fresh_tune/choice.json). The diffusion policy, sized for 2 CPU
# cores, is checked on tuning seeds first (its own folder, so the judge's choice stays the ACT's):
#   safari-experiment --config_path=configs/judge_fresh_diffusion_pick_place.yaml --tune=true --n_seeds=2 \
#       --output_dir=docs/results/judge_fresh_tune/diffusion/safari_fetch_pick_place
#   safari-experiment --config_path=configs/judge_fresh_diffusion_pick_place.yaml  # test seeds
study: judge
results_name: judge_fresh
band_split: false  # the rule its stored results ran: the band's shape and c from the same successes
output_dir: docs/results/judge_fresh/diffusion/safari_fetch_pick_place
choice_path: docs/results/judge_fresh_tune/choice.json
work_dir: outputs/judge_diffusion
env:
  type: safari_fetch_pick_place
  perturb_steps: 10
  obs_layout: split
first_seed: 10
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
