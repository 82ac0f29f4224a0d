# SAFARI as the judge of a LeRobot ACT on Sawyer nut-onto-peg (docs/results/judge/safari_sawyer_nut_peg/): every
# score of the judge as a predictor of the actor's failure, and the conformal stop's warning lead.
#   safari-experiment --config_path=configs/judge_nut_peg.yaml --tune=true  # tuning seeds (judge_tune/) first
#   safari-experiment --config_path=configs/judge_nut_peg.yaml              # test seeds
study: judge
env:
  type: safari_sawyer_nut_peg
  perturb_steps: 10  # as Table I's nut-peg: demos and tests start after 10 random actions
  obs_layout: split
n_demos: 40
recovery_steps: 150  # the expert's budget after a handover: one episode length
n_seeds: 10
