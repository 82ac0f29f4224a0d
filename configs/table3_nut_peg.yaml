# Table III on nut_peg: the default hybrid (one population of 32, residual, trajectory objective, trust region)
# against BC on the same networks, 10 seeds x 50 reserved test starts (docs/results/table3/safari_sawyer_nut_peg/test/).
#   safari-experiment --config_path=configs/table3_nut_peg.yaml
study: hybrid
env:
  type: safari_sawyer_nut_peg
  perturb_steps: 10
phase: test
n_seeds: 10
n_demos: 20
variants: [shoot32_residual_traj_b0.2_trust]
output_dir: docs/results/table3
