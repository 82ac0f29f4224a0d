# Table I + Fig. 5C on Sawyer nut-onto-peg: safari-experiment --config_path=configs/table1_nut_peg.yaml
# N = 20 demos per method (10 shared passive, 2 held out for calibration, + 10 per method). How N was chosen
# (tuning seeds, passive BC from perturbed starts, 2 seeds x 50 tests each; docs/results/table1_tune/choose_n/):
# N = 10: 49 %, N = 20: 56 %, N = 40: 44 % -> N = 20 sits in the informative 30-70 % band.
# al_restart (the gate picks the instance, the expert demonstrates it from its start) was added after
# four tuning seeds (docs/results/table1_tune/al_restart_nut_peg); its seeds ran after the others. So did
# al_relabel's (DAgger relabelling of the frames before a takeover), after six tuning seeds
# (docs/results/table1_tune/al_relabel_nut_peg).
experiment: table1
env:
  type: safari_sawyer_nut_peg
  perturb_steps: 10
# pl_retrain (pl's demos, its final policy trained from another seed) is the noise floor of every paired
# comparison in the table; it was added after the other methods had run.
methods: [pl, dart, zero, al, al_grace5, random, oracle, al_restart, al_relabel, pl_retrain]
n_demos: 20
initial_demos: 10
n_heldout: 2
retrain_every: 2
train_steps: 2000
final_train_steps: 3000
n_seeds: 12
n_test: 50
# The table was made before the std floor and before held-out frames far outside the training data were left
# out of calibration; later runs added to it (al_relabel) use the settings its seeds were made with.
policy:
  device: cpu
  state_std_floor: 0.0
  calibration_outlier_std: 0.0
