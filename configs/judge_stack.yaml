# SAFARI as the judge of a LeRobot ACT on the Fetch 2-cube stack (docs/results/judge/safari_fetch_stack/):
# every score of the judge as a predictor of the actor's failure, and the conformal stop's warning lead.
#   safari-experiment --config_path=configs/judge_stack.yaml              # test seeds
#   safari-experiment --config_path=configs/judge_stack.yaml --tune=true  # tuning seeds (judge_tune/)
study: judge
env:
  type: safari_fetch_stack
  perturb_steps: 0  # nominal starts, as Table I's stack (passive BC solves 0-4 % from perturbed ones)
  obs_layout: split
n_demos: 80  # Table I's stack budget
recovery_steps: 100  # the expert's budget after a handover: one episode length
n_seeds: 10
