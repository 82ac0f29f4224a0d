# Table I + Fig. 5C on the Fetch 2-cube stack: safari-experiment --config_path=configs/table1_stack.yaml
# Nominal starts (perturb_steps = 0): passive BC solves 0 % from 5 random steps and 0-4 % from 10 at
# N = 80-320, so perturbed starts measure nothing here. On nominal starts ZERO demonstrates the same start
# distribution as PL (it is PL with other instances), so AL - ZERO is a second draw of AL - PL.
# N = 80 demos per method (60 shared passive, 2 of them held out for calibration, + 20 per method). How N and
# the training length were chosen (tuning seeds, passive BC, 2 seeds x 50 nominal tests each;
# docs/results/table1_tune/choose_n/safari_fetch_stack/): N = 80 / 3000 steps 6 %, N = 80 / 10000 steps 13 %,
# N = 80 / 30000 steps 18 %, N = 160 / 10000 steps 20 %. No affordable N reaches the 30-70 % band; N = 80 with
# 30000 final steps is the best measured per unit of cost (a seed with every method ~20 min of one core).
experiment: table1
env:
  type: safari_fetch_stack
  perturb_steps: 0
# pl_retrain (pl's demos, its final policy trained from another seed) is the noise floor of every paired
# comparison in the table; it was added after the other methods had run.
# al_pool (the budgeted gate: the policy acts 4 instances, the expert demonstrates the one with the highest
# mean u from its start) was added after the other methods had run, with its setting fixed before any stack run.
methods: [pl, dart, zero, al, al_restart, random, oracle, pl_retrain, al_pool]
n_demos: 80
initial_demos: 60
n_heldout: 2
retrain_every: 4
train_steps: 3000
final_train_steps: 30000
n_seeds: 12
n_test: 50
# The table was started before held-out frames far outside the training data were left out of calibration
# (--policy.calibration_outlier_std, default 100 since); its seeds keep the setting they were made with.
policy:
  device: cpu
  calibration_outlier_std: 0.0
