# SAFARI as the judge of a LeRobot ACT on Sawyer nut-onto-peg (docs/results/judge/safari_sawyer_nut_peg/): every
# score of the judge as a predictor of the actor's failure, and the conformal stop's warning lead.
#   safari-experiment --config_path=configs/judge_nut_peg.yaml --tune=true  # tuning seeds (judge_tune/) first
#   safari-experiment --config_path=configs/judge_nut_peg.yaml              # test seeds
study: judge
band_split: false  # the rule its stored results ran: the band's shape and c from the same successes
env:
  type: safari_sawyer_nut_peg
  perturb_steps: 10  # as Table I's nut-peg: demos and tests start after 10 random actions
  obs_layout: split
# The setting, chosen on tuning seeds (docs/results/judge_tune/safari_sawyer_nut_peg/results.md): with 15-40
# perturbed demos both actors sit at the ceiling (ACT 98-99 %: too few failures to judge); with 5 (2 tuning
# seeds) ACT solves 58 % and SAFARI's BC head 41 % of the same starts (+17.0 points, 2 wins).
n_demos: 5
recovery_steps: 150  # the stored results' rule: one episode length past any handover, even past the horizon
n_seeds: 10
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
