# SAFARI as the judge of a LeRobot ACT on the Fetch 2-cube stack (docs/results/judge/safari_fetch_stack/):
# every score of the judge as a predictor of the actor's failure, and the conformal stop's warning lead.
#   safari-experiment --config_path=configs/judge_stack.yaml              # test seeds
#   safari-experiment --config_path=configs/judge_stack.yaml --tune=true  # tuning seeds (judge_tune/)
study: judge
band_split: false  # the rule its stored results ran: the band's shape and c from the same successes
env:
  type: safari_fetch_stack
  perturb_steps: 0  # nominal starts, as Table I's stack (passive BC solves 0-4 % from perturbed ones)
  obs_layout: split
n_demos: 80  # Table I's stack budget
recovery_steps: 100  # the stored results' rule: one episode length past any handover, even past the horizon
n_seeds: 10
# The actor, chosen on tuning seeds (docs/results/judge_tune/safari_fetch_stack/results.md): the pick-place ACT
# solved 0 % here, 12 000 steps of it 7 %; dim 128 / feedforward 512 / 2 encoder layers, 12 000 steps 15 %
# against SAFARI's BC head's 14 % on the same demos.
actor_steps: 12000
actor_fields:
  dim_model: 128
  dim_feedforward: 512
  n_heads: 4
  n_encoder_layers: 2
  n_decoder_layers: 1
  n_vae_encoder_layers: 1
  use_vae: false
  chunk_size: 10
  n_action_steps: 1
  optimizer_lr: 0.0003
  normalization_mapping: {VISUAL: MEAN_STD, STATE: MEAN_STD, ENV: MEAN_STD, ACTION: MEAN_STD}
