"""Every study starts from one front door: `safari-experiment --config_path=configs/<study>.yaml`."""

import re
import shlex
from pathlib import Path

import draccus
import pytest

from lerobot_safari.experiments.studies import STUDIES, load_study, study_of

REPO = Path(__file__).resolve().parents[1]
CONFIGS = sorted((REPO / "configs").glob("*.yaml"))
# The scripts that ran the studies before the front door, and the study each ran.
SCRIPT_STUDY = {
    "fig5b": "fig5b",
    "fault_study": "faults",
    "hybrid_study": "hybrid",
    "active_gate_study": "gates",
}


@pytest.mark.parametrize("path", CONFIGS, ids=[p.name for p in CONFIGS])
def test_every_config_names_a_study_and_parses(path, monkeypatch):
    monkeypatch.chdir(REPO)
    config_class, runner = load_study(study_of(path))
    cfg = draccus.parse(config_class, str(path), args=[])
    assert isinstance(cfg, config_class) and callable(runner)


def test_an_unknown_study_is_refused_naming_the_choices(tmp_path):
    path = tmp_path / "x.yaml"
    path.write_text("study: fig9\n")
    with pytest.raises(ValueError, match=r"study 'fig9' is unknown; choose one of \[.*'fig5b'"):
        study_of(path)


def rerun_pairs() -> list[tuple[Path, str, str]]:
    """(results.md, the script command that made it, its front-door rerun command)."""
    pairs = []
    for md in sorted((REPO / "docs" / "results").rglob("results.md")):
        text = md.read_text()
        made = re.findall(r"Made by: `(python scripts/\w+\.py[^`]*)`", text)
        rerun = re.findall(r"Rerun [^`]*`(safari-experiment [^`]*)`", text)
        if made and not made[-1].startswith("python scripts/compare_experiments"):
            pairs.append((md, made[-1], rerun[-1] if rerun else ""))
    return pairs


PAIRS = rerun_pairs()


@pytest.mark.parametrize(
    ("md", "made_by", "rerun"), PAIRS, ids=[str(p[0].relative_to(REPO / "docs")) for p in PAIRS]
)
def test_every_stored_study_reruns_through_the_front_door_with_the_same_settings(
    md, made_by, rerun, monkeypatch
):
    monkeypatch.chdir(REPO)
    assert rerun, f"{md} was made by a script and names no front-door command"
    args = shlex.split(rerun)[1:]
    path = next(a.split("=", 1)[1] for a in args if a.startswith("--config_path="))
    config_class, _ = load_study(study_of(path))
    new = draccus.parse(config_class, path, args=[a for a in args if not a.startswith("--config_path=")])
    script, *old_args = shlex.split(made_by)[1:]
    name = Path(script).stem
    if name == "stop_study":  # argparse: policy folders, then --output_dir
        folders = [a for a in old_args if not a.startswith("--") and a != "docs/results/stop"]
        assert [str(p) for p in new.policies] == folders and str(new.output_dir) == "docs/results/stop"
        return
    assert SCRIPT_STUDY[name] == study_of(path)
    assert new == draccus.parse(config_class, None, args=old_args)


def test_every_study_config_names_the_study_it_is_registered_as():
    from lerobot_safari.experiments.demos.config import EXPERIMENTS

    assert set(SCRIPT_STUDY.values()) <= set(STUDIES)
    for name in STUDIES:
        config_class, _ = load_study(name)
        fields = config_class.__dataclass_fields__
        if "study" in fields:
            assert fields["study"].default == name
        else:  # Table I / Fig. 5A / Table II name it in `experiment`
            assert name in EXPERIMENTS and "experiment" in fields
