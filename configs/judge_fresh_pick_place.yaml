# Issue #41's fresh test of the judge on pick-place (docs/results/judge_fresh/safari_fetch_pick_place/): seeds
# 10-19, never run before (their own demos, test starts 1500..1999, validation starts 3500..3999), every score
# and rule of the judge side by side, the point of no return within the episode's own steps. The judge's default
# is chosen on tuning seeds (judge_fresh_tune/) by `report.choose_judge`, committed before the test run:
#   safari-experiment --config_path=configs/judge_fresh_pick_place.yaml --tune=true  # tuning seeds first
#   safari-experiment --config_path=configs/judge_fresh_pick_place.yaml              # test seeds
study: judge
results_name: judge_fresh
band_split: false  # the rule its stored results ran: the band's shape and c from the same successes
env:
  type: safari_fetch_pick_place
  perturb_steps: 10
  obs_layout: split
first_seed: 10
n_seeds: 10
lerobot_eval_seeds: []
