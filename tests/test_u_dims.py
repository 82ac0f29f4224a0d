import torch

from lerobot_safari.envs.configs import SafariFetchPickPlaceEnv
from lerobot_safari.experiments.u_dims import dae_error_per_dim, u_dims_report
from lerobot_safari.imagination import denoising_error
from tests.conftest import REPO_ID


def test_u_dims_report_names_the_dims_of_the_peak(demo_root):
    report = u_dims_report(
        demo_root, REPO_ID, SafariFetchPickPlaceEnv(perturb_steps=10), 6, 2, 200, [3_000_000, 3_000_001]
    )
    assert [e["start"] for e in report["episodes"]] == [3_000_000, 3_000_001]
    for e in report["episodes"]:
        assert len(e["top_dims"]) == 4 and all(0 <= d < 28 for d in e["top_dims"])
        assert e["top_dim_errors"] == sorted(e["top_dim_errors"], reverse=True)
        assert sum(e["top_dim_errors"]) <= e["peak_dae_error"] + 1e-4


def test_dae_error_per_dim_sums_to_the_denoising_error(trained):
    policy, states = trained["policy"], trained["train_states"][:16]
    torch.testing.assert_close(
        dae_error_per_dim(policy, states).sum(-1), denoising_error(policy.model.dae, states)
    )
