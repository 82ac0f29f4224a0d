# Issue #41's fresh test of the judge on safari_fetch_stack (docs/results/judge_fresh/safari_fetch_stack/): seeds
# 10-19, never run before (their own demos, test starts 1500..1999, validation starts 3500..3999), every score and
# rule of the judge side by side, the point of no return within the episode's own steps; the task's settings and
# actor as configs/judge_stack.yaml. The judge's default is chosen on tuning seeds (judge_fresh_tune/) first:
#   safari-experiment --config_path=configs/judge_fresh_stack.yaml --tune=true  # tuning seeds first
#   safari-experiment --config_path=configs/judge_fresh_stack.yaml              # test seeds
study: judge
results_name: judge_fresh
band_split: false  # the rule its stored results ran: the band's shape and c from the same successes
first_seed: 10
n_seeds: 10
lerobot_eval_seeds: []
env:
  type: safari_fetch_stack
  perturb_steps: 0  # nominal starts, as Table I's stack (passive BC solves 0-4 % from perturbed ones)
  obs_layout: split
n_demos: 80  # Table I's stack budget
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
