# Issue #41's second fresh test of the judge on safari_fetch_stack (docs/results/judge_fresh2/safari_fetch_stack/):
# seeds 20-29, never run before (their own demos, test starts 3 000 000 + 50 (k - 20) in the second reserved block,
# validation starts 4000..4499), the band split (band_split), the task's settings and actor as
# configs/judge_fresh_stack.yaml. Reported against the judge and stop rule chosen on judge_fresh2's tuning seeds
# (docs/results/judge_fresh2_tune/choice.json: pick-place's, committed before any of these seeds ran):
#   safari-experiment --config_path=configs/judge_fresh2_stack.yaml
study: judge
results_name: judge_fresh2
band_split: true
first_seed: 20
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
