# Fig. 5B: failure prediction against the imagined steps T, on pick-place (docs/results/fig5b/).
#   safari-experiment --config_path=configs/fig5b_pick_place.yaml              # test seeds
#   safari-experiment --config_path=configs/fig5b_pick_place.yaml --tune=true  # tuning seeds (fig5b_tune/)
study: fig5b
env:
  perturb_steps: 10
horizons: [0, 1, 2, 5, 10]
n_seeds: 5
