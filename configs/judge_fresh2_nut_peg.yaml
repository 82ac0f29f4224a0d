# Issue #41's second fresh test of the judge on safari_sawyer_nut_peg
# (docs/results/judge_fresh2/safari_sawyer_nut_peg/): seeds 20-29, never run before (their own demos, test starts
# 3 000 000 + 50 (k - 20) in the second reserved block, validation starts 4000..4499), the band split
# (band_split), the task's settings and actor as configs/judge_fresh_nut_peg.yaml. Reported against the judge and
# stop rule chosen on judge_fresh2's tuning seeds (docs/results/judge_fresh2_tune/choice.json: pick-place's,
# committed before any of these seeds ran):
#   safari-experiment --config_path=configs/judge_fresh2_nut_peg.yaml
study: judge
results_name: judge_fresh2
band_split: true
first_seed: 20
n_seeds: 10
lerobot_eval_seeds: []
env:
  type: safari_sawyer_nut_peg
  perturb_steps: 10  # as Table I's nut-peg: demos and tests start after 10 random actions
  obs_layout: split
# The setting, chosen on tuning seeds (docs/results/judge_tune/safari_sawyer_nut_peg/results.md): with 15-40
# perturbed demos both actors sit at the ceiling (ACT 98-99 %: too few failures to judge); with 5 (2 tuning
# seeds) ACT solves 58 % and SAFARI's BC head 41 % of the same starts (+17.0 points, 2 wins).
n_demos: 5
actor_steps: 12000
actor_fields:
  dim_model: 128
  dim_feedforward: 512
  n_heads: 4
  n_encoder_layers: 2
  n_decoder_layers: 1
  n_vae_encoder_layers: 1
  chunk_size: 10
  n_action_steps: 1
  optimizer_lr: 0.0003
  use_vae: false
  normalization_mapping: {VISUAL: MEAN_STD, STATE: MEAN_STD, ENV: MEAN_STD, ACTION: MEAN_STD}
