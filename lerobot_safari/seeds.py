"""The one home of the episode-seed ranges: which env starts train, tune, validate and test.

demos            safari-record's default starts; experiments record from DEMO_SEED_START + 1000 k
test             TEST_SEEDS (1000-1999): reserved; safari-record refuses them, `lerobot-eval --seed=1000` uses them;
                 SECOND_TEST_SEEDS (3 000 000 on): reserved too, experiment seeds whose starts run past the first
                 block (seed 20 on at 50 each) continue there (`experiment_test_starts`)
tuning           TUNING_SEED_START (2000) onwards: settings are chosen here, never on test starts
validation       VALIDATION_SEED_START (3000) onwards: the actor's rollouts a stop level is calibrated on
far offsets      TUNING_SEED_OFFSET (tuning runs of a study), REFERENCE_SEED_OFFSET (the active loop's own
                 reference rollouts): every start of such a run far from the reported ones
"""

TEST_SEED_START = 1000
TEST_SEED_COUNT = 1000
TEST_SEEDS = range(TEST_SEED_START, TEST_SEED_START + TEST_SEED_COUNT)
# The second reserved block: far from every other range (demos of experiment seed k at 10 000 + 1000 k, tuning runs
# at +1 000 000 and +2 000 000, reference rollouts at +5 000 000).
SECOND_TEST_SEED_START = 3_000_000
SECOND_TEST_SEEDS = range(SECOND_TEST_SEED_START, SECOND_TEST_SEED_START + TEST_SEED_COUNT)
TUNING_SEED_START = TEST_SEED_START + TEST_SEED_COUNT  # 2000
VALIDATION_SEED_START = 3000
# The fault study's validation starts (its stored results were run so): outside its demo seeds and the test range.
FAULT_VALIDATION_SEED_START = 900
DEMO_SEED_START = 10_000
TUNING_SEED_OFFSET = 1_000_000
REFERENCE_SEED_OFFSET = 5_000_000


def validation_seeds(n: int, first: int = VALIDATION_SEED_START) -> list[int]:
    """n validation starts from `first` on, refused where they would touch the reserved test starts."""
    seeds = list(range(first, first + n))
    if set(seeds) & set(TEST_SEEDS):
        raise ValueError(
            f"validation starts {seeds[0]}..{seeds[-1]} overlap the reserved test starts "
            f"{TEST_SEED_START}..{TEST_SEED_START + TEST_SEED_COUNT - 1}: start them at {VALIDATION_SEED_START} or later"
        )
    return seeds


def is_test_seed(seed: int) -> bool:
    """Whether an env start is reserved for testing (either block): recorders refuse it."""
    return seed in TEST_SEEDS or seed in SECOND_TEST_SEEDS


def experiment_test_starts(k: int, n_test: int, offset: int = 0) -> list[int]:
    """Experiment seed k's own n_test test starts: k * n_test on from the first reserved block, continued in the
    second once the first is used up (at 50 each, seeds 0-19 fill the first, 20-39 the second), shifted by
    `offset` (a tuning run's). A seed whose starts would straddle the two blocks, or run past the second, is an
    error."""
    first = k * n_test
    if first + n_test <= TEST_SEED_COUNT:
        start = TEST_SEED_START + first
    elif first >= TEST_SEED_COUNT and first + n_test <= 2 * TEST_SEED_COUNT:
        start = SECOND_TEST_SEED_START + first - TEST_SEED_COUNT
    else:
        raise ValueError(
            f"experiment seed {k} with n_test={n_test} needs test starts {first}..{first + n_test - 1} of the "
            f"{2 * TEST_SEED_COUNT} reserved ones, within one block of {TEST_SEED_COUNT}: choose n_test dividing "
            f"{TEST_SEED_COUNT} and seeds below {2 * TEST_SEED_COUNT // max(n_test, 1)}"
        )
    return list(range(offset + start, offset + start + n_test))
