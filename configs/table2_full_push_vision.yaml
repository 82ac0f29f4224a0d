# Table II at full power: Sawyer push from the 32x32 camera, N = 50 demos; every method collects the share
# gamma of them (gamma = 0: PL, N passive demos), paired by seed on the seed's own 25 test starts
# (docs/results/table2/full_power/). The 5-seed table before it: configs/table2_push_vision.yaml.
#   safari-experiment --config_path=configs/table2_full_push_vision.yaml --workers=2
# The gate's settings are fixed on tuning seeds before any test run (docs/protocol.md); candidates: these
# settings, the expert's 100 steps past the horizon after a takeover (--recovery_steps=100: 55 of the first
# attempt's 58 takeovers failed), today's calibration (--policy.state_std_floor=0.05
# --policy.calibration_outlier_std=100):
#   safari-experiment --config_path=configs/table2_full_push_vision.yaml --tune=true --n_seeds=3 \
#     '--methods=[al,al_restart]' --output_dir=docs/results/table2_tune/full_power
# Chosen by the rule fixed before they ran: these settings (docs/results/table2_tune/full_power/choice.md).
experiment: table2
env:
  type: safari_sawyer_push_vision
  perturb_steps: 10
policy:
  vision_encoder_path: docs/results/table2/encoder
  u_thr: 0.9  # the 5-seed table's gate (chosen on a tuning seed: 1.5 missed the silent failures)
  state_std_floor: 0.0  # the 5-seed table's calibration
  calibration_outlier_std: 0.0
methods: [al, al_restart, zero, dart, random, oracle]
gammas: [0.0, 0.5, 0.8]
n_demos: 50
n_heldout: 2
initial_demos: 10
retrain_every: 5
train_steps: 2000
final_train_steps: 3000
n_seeds: 12
first_seed: 12  # seeds 12-23: test starts 1300-1599, which no earlier Table II run has seen
n_test: 25
output_dir: docs/results/table2/full_power
# Reported beside the table (results.md), not part of it: the first attempt, abandoned on test seeds.
abandoned: [docs/results/table2/u_thr1.5_first_attempt]
