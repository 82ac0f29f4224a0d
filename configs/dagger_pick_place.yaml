# Robot-gated DAgger for a LeRobot ACT on Fetch pick-and-place (docs/results/judge/dagger/safari_fetch_pick_place/):
# the judge's takeovers vs random takeovers, ZERO and PL, every arm the same expert frames, ACT fine-tuned from
# its checkpoint on initial demos + the arm's data, tested on its own perturbed test starts.
#   safari-experiment --config_path=configs/dagger_pick_place.yaml              # test seeds
#   safari-experiment --config_path=configs/dagger_pick_place.yaml --tune=true  # tuning seeds
study: dagger
env:
  type: safari_fetch_pick_place
  perturb_steps: 10  # active and test episodes start after 10 random actions; initial demos from nominal ones
  obs_layout: split
n_demos: 10
n_heldout: 2
expert_frames: 300
n_seeds: 10
