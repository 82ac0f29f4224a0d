"""Every study, by the name its config gives (`study:` or, for the demonstrations experiments, `experiment:`).

`safari-experiment --config_path=configs/<study>.yaml` reads that name and runs the study's config class and
runner; each name maps to "module:ConfigClass:runner", imported only when that study runs.
"""

import importlib

STUDIES = {
    "table1": "lerobot_safari.experiments.demos:ExperimentConfig:run_experiment",  # Table I, Fig. 5C
    "fig5a": "lerobot_safari.experiments.demos:ExperimentConfig:run_experiment",
    "table2": "lerobot_safari.experiments.demos:ExperimentConfig:run_experiment",  # Table II: methods x gamma
    "fig5b": "lerobot_safari.experiments.fig5b:Fig5BConfig:run_fig5b",  # failure prediction vs T
    "hybrid": "lerobot_safari.experiments.hybrid_study:HybridStudyConfig:run_hybrid_study",  # Table III
    "faults": "lerobot_safari.experiments.fault_study:FaultStudyConfig:run_fault_study",
    "stop": "lerobot_safari.experiments.stop_study:StopStudyConfig:run_stop_study_config",
    "gates": "lerobot_safari.experiments.gate_study:GateStudyConfig:run_gate_study",
    "judge": "lerobot_safari.experiments.judge:JudgeStudyConfig:run_judge_study",  # SAFARI judges ACT
    "dagger": "lerobot_safari.experiments.judge.dagger:DaggerStudyConfig:run_dagger_study",  # DAgger for ACT
    "crash": "lerobot_safari.experiments.crash_study:CrashStudyConfig:run_crash_study",
}


def study_of(config_path) -> str:
    """The study a config file names; a config without a name is a demonstrations experiment (table1)."""
    import yaml

    with open(config_path) as f:
        data = yaml.safe_load(f) or {}
    name = data.get("study") or data.get("experiment") or "table1"
    if name not in STUDIES:
        raise ValueError(f"{config_path}: study {name!r} is unknown; choose one of {sorted(STUDIES)}")
    return name


def load_study(name: str):
    """(config class, runner) of a study."""
    module, config_class, runner = STUDIES[name].split(":")
    mod = importlib.import_module(module)
    return getattr(mod, config_class), getattr(mod, runner)
