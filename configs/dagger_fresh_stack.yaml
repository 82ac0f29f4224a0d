# Issue #41's fresh test of robot-gated DAgger on safari_fetch_stack
# (docs/results/judge_fresh/dagger/safari_fetch_stack/):
# seeds 10-19, never run before (their own demos, active, validation and test starts), the rule chosen so far
# (gate_threshold validation_frames); the task's settings, arms and actor as configs/dagger_stack.yaml.
#   safari-experiment --config_path=configs/dagger_fresh_stack.yaml
study: dagger
results_name: judge_fresh
first_seed: 10
n_seeds: 10
env:
  type: safari_fetch_stack
  perturb_steps: 0  # nominal starts, as the stack's judge study and Table I (perturbed: passive BC 0-4 %)
  obs_layout: split
# The stack judge study's demos and ACT (configs/judge_stack.yaml: 80 demos, ACT 22.6 % on test seeds).
n_demos: 80
n_heldout: 4
# 300 frames are 3 stack episodes against 80 demos' 8000 frames: the budget is 10 episodes' worth.
expert_frames: 1000
finetune_steps: 4000
# Nominal active starts: PL's demos would be ZERO's, so PL is left out.
arms: [judge, random, zero, none]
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
