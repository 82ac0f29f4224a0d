"""Table I, Fig. 5A/5C and Table II: do demonstrations the robot asks for train a better policy than passive ones?

An experiment is one seed (the paper, Sec. IV.A): its own initial passive demos, then every method adds
demos until each has the same count N, one BC policy per method is trained on its N demos (SAFARI's BC
head, beta = 0, so that only the data differs), and every method of the seed is tested on the seed's own
test starts (perturbed, as in the original experiments). Methods:

- pl: N passive expert demos from the nominal reset (Passive Learning);
- pl_retrain: pl's demos, its final policy trained from another seed (the noise floor of a paired
  comparison: how often, and by how much, one training of the same data beats another);
- dart: the extra demos recorded with DART noise on the executed action (labels stay clean);
- zero: the expert takes over at step 0 of a perturbed start (the ZERO control: "see the test starts");
- al: SAFARI's uncertainty gate (Active Learning, Sec. III.C), and its variants (al_grace5, al_start_x2,
  al_restart: on a query the expert demonstrates the same instance from its start instead of taking over;
  al_pool: the budgeted gate, which asks for the least certain of every 4 instances the policy acted);
- random: the expert takes over at a uniformly random step (Random On-Policy);
- oracle: the expert takes over when |a_policy - a_expert| exceeds a margin (sim only: an upper bound for
  any gate).

Fig. 5A runs `al` with the share of active demos gamma = (N - initial) / N swept (gamma = 0 is PL).
Resumable: a seed whose result file exists is skipped, and within a seed a method whose result exists.
"""

from lerobot_safari.experiments.demos.compare import compare_experiments, tuning_choice
from lerobot_safari.experiments.demos.config import (
    METHODS,
    ExperimentConfig,
    check_reusable,
    own_test_seeds,
    run_settings,
    seed_runs,
)
from lerobot_safari.experiments.demos.report import markdown, summarize, win_share
from lerobot_safari.experiments.demos.run import final_train_seed, run_experiment

__all__ = [
    "METHODS", "ExperimentConfig", "check_reusable", "compare_experiments", "final_train_seed", "markdown",
    "own_test_seeds", "run_experiment", "run_settings", "seed_runs", "summarize", "tuning_choice", "win_share",
]  # fmt: skip
