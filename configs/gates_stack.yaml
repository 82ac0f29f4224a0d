# Where does each gate ask on the 2-cube stack? (docs/results/active_gates/safari_fetch_stack/)
#   safari-experiment --config_path=configs/gates_stack.yaml
study: gates
env:
  type: safari_fetch_stack
  perturb_steps: 0  # as the stored run: --env.type=safari_fetch_stack took the type's default, nominal starts
initial_demos: 50
active_demos: 20
retrain_every: 4
gates: [uncertainty, uncertainty_start_x2, zero, random, oracle]
