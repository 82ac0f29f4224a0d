# Issue #41's second fresh test of the judge on pick-place (docs/results/judge_fresh2/safari_fetch_pick_place/):
# the band's shape and its conformal c now from the two halves of the successes (band_split, FAIL-Detect's split;
# the first fresh test, judge_fresh/, fit both on the same successes and its band stopped 0.17 of the successes at
# a nominal 0.1). A rule changed after a test attempt runs again on seeds never used: 20-29, their own demos, test
# starts in the second reserved block (3 000 000 + 50 (k - 20)), validation starts 4000..4499, and new tuning seeds
# (the same seeds at the tuning offset). The judge is chosen on those tuning seeds by `report.choose_judge`
# (unchanged since 499d29f) before the test seeds run:
#   safari-experiment --config_path=configs/judge_fresh2_pick_place.yaml --tune=true  # tuning seeds first
#   safari-experiment --config_path=configs/judge_fresh2_pick_place.yaml              # test seeds
study: judge
results_name: judge_fresh2
band_split: true
env:
  type: safari_fetch_pick_place
  perturb_steps: 10
  obs_layout: split
first_seed: 20
n_seeds: 10
lerobot_eval_seeds: []
