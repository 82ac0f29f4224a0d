import pytest

from lerobot_safari.seeds import (
    SECOND_TEST_SEED_START,
    SECOND_TEST_SEEDS,
    TEST_SEEDS,
    TUNING_SEED_OFFSET,
    experiment_test_starts,
    is_test_seed,
)


def test_each_experiment_seed_has_its_own_test_starts_in_a_reserved_block():
    assert experiment_test_starts(0, 50) == list(range(1000, 1050))
    assert experiment_test_starts(19, 50) == list(range(1950, 2000))  # the first block's last seed at 50 each
    assert experiment_test_starts(20, 50) == list(range(SECOND_TEST_SEED_START, SECOND_TEST_SEED_START + 50))
    assert experiment_test_starts(79, 25) == list(
        range(SECOND_TEST_SEED_START + 975, SECOND_TEST_SEED_START + 1000)
    )
    assert (
        experiment_test_starts(20, 50, TUNING_SEED_OFFSET)[0] == TUNING_SEED_OFFSET + SECOND_TEST_SEED_START
    )
    seeds = [s for k in range(40) for s in experiment_test_starts(k, 50)]
    assert len(set(seeds)) == len(seeds) == 2000 and all(is_test_seed(s) for s in seeds)
    with pytest.raises(ValueError, match="experiment seed 16 with n_test=60"):
        experiment_test_starts(16, 60)  # 960..1019 would straddle the two blocks
    with pytest.raises(ValueError, match="experiment seed 40 with n_test=50"):
        experiment_test_starts(40, 50)


def test_both_reserved_blocks_are_test_seeds_and_nothing_between():
    assert is_test_seed(TEST_SEEDS.start) and is_test_seed(TEST_SEEDS.stop - 1)
    assert is_test_seed(SECOND_TEST_SEEDS.start) and is_test_seed(SECOND_TEST_SEEDS.stop - 1)
    assert not any(is_test_seed(s) for s in (999, TEST_SEEDS.stop, 10_000, SECOND_TEST_SEEDS.stop))


def test_active_episodes_skip_both_reserved_blocks():
    from lerobot_safari.record.active import try_seeds

    assert try_seeds(TEST_SEEDS.start - 1, 2) == [TEST_SEEDS.start - 1, TEST_SEEDS.stop]
    assert try_seeds(SECOND_TEST_SEED_START - 1, 2) == [SECOND_TEST_SEED_START - 1, SECOND_TEST_SEEDS.stop]
