# Issue #41's fresh test of the judge on safari_sawyer_nut_peg (docs/results/judge_fresh/safari_sawyer_nut_peg/):
# seeds 10-19, never run before (their own demos, test starts 1500..1999, validation starts 3500..3999), every score
# and rule of the judge side by side, the point of no return within the episode's own steps; the task's settings and
# actor as configs/judge_nut_peg.yaml. The judge's default is chosen on tuning seeds (judge_fresh_tune/) first:
#   safari-experiment --config_path=configs/judge_fresh_nut_peg.yaml --tune=true  # tuning seeds first
#   safari-experiment --config_path=configs/judge_fresh_nut_peg.yaml              # test seeds
study: judge
results_name: judge_fresh
band_split: false  # the first fresh test's rule: the band's shape and c from the same successes
first_seed: 10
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
