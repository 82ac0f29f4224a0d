"""The one home of the episode-seed ranges: which env starts train, tune, validate and test.

demos            safari-record's default starts; experiments record from DEMO_SEED_START + 1000 k
test             TEST_SEEDS (1000-1999): reserved; safari-record refuses them, `lerobot-eval --seed=1000` uses them
tuning           TUNING_SEED_START (2000) onwards: settings are chosen here, never on test starts
validation       VALIDATION_SEED_START (3000) onwards: the actor's rollouts a stop level is calibrated on
far offsets      TUNING_SEED_OFFSET (tuning runs of a study), REFERENCE_SEED_OFFSET (the active loop's own
                 reference rollouts): every start of such a run far from the reported ones
"""

TEST_SEED_START = 1000
TEST_SEED_COUNT = 1000
TEST_SEEDS = range(TEST_SEED_START, TEST_SEED_START + TEST_SEED_COUNT)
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
