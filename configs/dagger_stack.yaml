# Robot-gated DAgger for a LeRobot ACT on the Fetch 2-cube stack (docs/results/judge/dagger/safari_fetch_stack/;
# the gate rule on tuning seeds: docs/results/judge_tune/dagger/safari_fetch_stack/README.md): the judge's
# takeovers vs random takeovers and ZERO, every arm the same expert frames, ACT fine-tuned from its checkpoint
# on initial demos + the arm's data. Resumes per seed (~27 min per seed per core here).
#   safari-experiment --config_path=configs/dagger_stack.yaml                           # test seeds
#   safari-experiment --config_path=configs/dagger_stack.yaml --tune=true --n_seeds=2  # tuning seeds
study: dagger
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
n_seeds: 10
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
