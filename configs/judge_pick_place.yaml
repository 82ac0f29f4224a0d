# SAFARI as the judge of a LeRobot ACT on pick-place (docs/results/judge/safari_fetch_pick_place/): every
# score of the judge as a predictor of the actor's failure, and the conformal stop's warning lead.
#   safari-experiment --config_path=configs/judge_pick_place.yaml              # test seeds
#   safari-experiment --config_path=configs/judge_pick_place.yaml --tune=true  # tuning seeds (judge_tune/)
study: judge
band_split: false  # the rule its stored results ran: the band's shape and c from the same successes
env:
  type: safari_fetch_pick_place
  perturb_steps: 10
  obs_layout: split
recovery_steps: 50  # the stored results' rule: 50 expert steps past any handover, even past the horizon
n_seeds: 10
