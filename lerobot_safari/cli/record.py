"""safari-record: demonstrations into a LeRobotDataset v3 (lerobot-record's flags) — passive, DART, or
asked for by the robot (active learning).

    safari-record --env.type=safari_fetch_pick_place --dataset.repo_id=local/pp \\
        --dataset.root=outputs/datasets/pp --dataset.num_episodes=50
    safari-record ... --mode=dart --dart_noise_std=0.1      # DART: noisy execution, clean labels
    safari-record ... --resume=true --dataset.num_episodes=20   # append 20 more episodes

    # Active: append 10 robot-requested demos to the demos in DIR (trains and calibrates SAFARI itself):
    safari-record --env.type=safari_fetch_pick_place --env.perturb_steps=10 --mode=active \\
        --dataset.repo_id=local/pp --dataset.root=DIR --dataset.num_episodes=10
    #   --active.gate=zero|random|ensemble|oracle   the controls; --active.retrain_every=1 (the paper)
    #   --active.solved_reference=0   the paper's reference alone (default: the held-out demos' u pooled with
    #                                 the u of episodes the robot solved without asking)
    #   --judge.path=...     start from a trained, calibrated SAFARI policy (the judge; it acts too
    #                        unless --actor.path names another policy)
    #   --resume=true        continue an interrupted active phase (seeds, counts, latest checkpoint)

    # Active, on a real robot with a human expert (any LeRobot robot/teleoperator pair):
    safari-record --mode=active --robot.type=so101_follower --robot.port=/dev/ttyACM0 \\
        --teleop.type=so101_leader --teleop.port=/dev/ttyACM1 --judge.path=... \\
        --dataset.repo_id=me/so101_demos --dataset.root=DIR --dataset.num_episodes=10

Every finished episode is durable on disk as soon as it is saved; an interruption loses only the episode
in progress, and `--resume=true` continues with the next unused seed.
"""

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

from lerobot.configs import PreTrainedConfig, parser
from lerobot.envs.configs import EnvConfig
from lerobot.robots import RobotConfig
from lerobot.teleoperators import TeleoperatorConfig

from lerobot_safari.cli.common import run_cli
from lerobot_safari.configuration_safari import SafariConfig
from lerobot_safari.envs.configs import TEST_SEED_START, SafariFetchPickPlaceEnv
from lerobot_safari.envs.experts import make_expert
from lerobot_safari.envs.factory import make_env, task_description
from lerobot_safari.hub import dataset_description, push_dataset, write_dataset_card
from lerobot_safari.live_view import make_live_view
from lerobot_safari.record.active import (
    ActiveConfig,
    ActiveSession,
    load_bundle_from_policy_path,
    open_demos,
    run_active,
)
from lerobot_safari.record.loop import (
    RECORD_MODES,
    Devices,
    DurableRecorder,
    SimFrames,
    record_expert_episodes,
)

MODES = (*RECORD_MODES, "active")


def register_lerobot_devices() -> None:
    """Import LeRobot's robot and teleoperator config modules (as lerobot-record does) so that
    `--robot.type=...` / `--teleop.type=...` parse."""
    import importlib

    for module in (
        "lerobot.robots.so_follower",
        "lerobot.robots.koch_follower",
        "lerobot.robots.omx_follower",
        "lerobot.robots.bi_so_follower",
        "lerobot.teleoperators.so_leader",
        "lerobot.teleoperators.koch_leader",
        "lerobot.teleoperators.omx_leader",
        "lerobot.teleoperators.bi_so_leader",
        "lerobot.teleoperators.keyboard",
        "lerobot.teleoperators.gamepad",
    ):
        try:
            importlib.import_module(module)
        except ImportError as e:  # a device whose driver extra is not installed cannot be chosen
            logging.debug("LeRobot device module %s not available: %s", module, e)


register_lerobot_devices()


@dataclass
class SafariDatasetRecordConfig:
    # Dataset identifier, e.g. `local/fetch_pick_place` or `{hf_user}/{name}` for the Hub.
    repo_id: str = "local/safari_demos"
    # Local folder of the dataset (must not exist yet unless --resume). Default: $HF_LEROBOT_HOME/{repo_id}.
    root: str | Path | None = None
    # Number of episodes to record in this run (failed expert episodes are discarded and do not count).
    num_episodes: int = 50
    # Task string stored with every frame; defaults to the env's task description.
    single_task: str | None = None
    # Upload to the Hugging Face Hub when done.
    push_to_hub: bool = False
    private: bool = False
    tags: list[str] | None = None
    # Store camera frames as MP4 videos instead of PNG images in parquet. Off by default: 32x32 frames are
    # tiny, PNG is lossless and decodes without FFmpeg, and training reads random frames fast.
    video: bool = False


@dataclass
class ActorPath:
    path: str | None = None


@dataclass
class GuardPath:
    # A safari-guard folder or Hub id (active mode): its actor acts, its judge judges, and its query threshold
    # (safari-guard's: the judge's rule over every frame of this actor's successful validation rollouts; a
    # folder without one: its conformal stop threshold) is the query threshold. In place of --actor.path and
    # --judge.path.
    path: str | None = None


@dataclass
class SafariRecordConfig:
    env: EnvConfig = field(default_factory=SafariFetchPickPlaceEnv)
    dataset: SafariDatasetRecordConfig = field(default_factory=SafariDatasetRecordConfig)
    # Seed of the first episode; later episodes use the next seeds (seeds reserved for testing are refused).
    seed: int = 0
    # passive: the expert's actions are executed; dart: expert action + N(0, dart_noise_std^2) is executed
    # and the clean expert action is stored (Laskey et al. 2017); active: the policy acts and the expert
    # takes over when the gate fires (`--active.*`); --dataset.num_episodes counts robot-requested demos.
    mode: str = "passive"
    # DART noise (action units, all 4 dims, clipped to [-1, 1]). 0.1 keeps the Fetch experts' success at
    # 100 percent (pick-and-place) and ~90 percent (stack) while visibly widening the visited states.
    dart_noise_std: float = 0.1
    # Append to an existing dataset at --dataset.root, continuing after its largest recorded seed (active:
    # continue the interrupted active phase in --active.output_dir).
    resume: bool = False
    # Active learning: the gate, retraining, held-out calibration episodes.
    active: ActiveConfig = field(default_factory=ActiveConfig)
    # Active learning: the SAFARI config to train (--policy.type=safari --policy.beta=...). Default:
    # SafariConfig's defaults.
    policy: PreTrainedConfig | None = None
    # Active learning: a trained and calibrated SAFARI policy to start from (--judge.path=..., its config
    # overridable as --judge.u_thr=...): it judges, and acts unless --actor.path names another policy (as in
    # safari-guard --actor.path=A --judge.path=J).
    judge: PreTrainedConfig | None = None
    # Real hardware (active mode): any LeRobot robot and teleoperator, e.g. --robot.type=so101_follower
    # --teleop.type=so101_leader. Without them the sim of --env.type is the robot and its scripted expert
    # the teleoperator.
    robot: RobotConfig | None = None
    teleop: TeleoperatorConfig | None = None
    # Active mode: any pretrained LeRobot policy (ACT, diffusion, ...; a folder or Hub id) acts, run as LeRobot
    # runs it, while SAFARI (--judge.path, or a fresh --policy.*) judges every step and the expert takes over when the gate fires.
    # Default: SAFARI's own BC head (or --active.actor=hybrid) acts.
    actor: ActorPath = field(default_factory=lambda: ActorPath())
    guard: GuardPath = field(default_factory=lambda: GuardPath())
    # Hardware only: control rate, episode and reset time limits, spoken alerts (LeRobot's log_say).
    fps: int = 30
    episode_time_s: float = 60.0
    reset_time_s: float = 30.0
    play_sounds: bool = True
    # See it live (LeRobot's flag; needs lerobot[viz]): camera frames, u(s_t), the thresholds and the query
    # events in the rerun viewer, or, with display_save_path, into a rerun recording file (no viewer).
    display_data: bool = False
    display_save_path: Path | None = None

    def __post_init__(self):
        if parser.get_path_arg("policy"):
            raise ValueError(
                "--policy.path is --judge.path in safari-record (as in safari-guard): the trained SAFARI policy "
                "that judges, and acts unless --actor.path is given; --policy.* configures a fresh SAFARI"
            )
        judge_path = parser.get_path_arg("judge")
        if judge_path:
            cli_overrides = parser.get_cli_overrides("judge") or []
            self.judge = PreTrainedConfig.from_pretrained(judge_path, cli_overrides=cli_overrides)
            self.judge.pretrained_path = Path(judge_path)
        for name, config in (("policy", self.policy), ("judge", self.judge)):
            if config is not None and not isinstance(config, SafariConfig):
                raise ValueError(
                    f"--{name} must be a SAFARI policy (type 'safari'), got type {config.type!r}"
                )
        if self.policy is not None and self.judge is not None:
            raise ValueError(
                "--judge.path brings its own config: drop --policy.* (override as --judge.<field>)"
            )
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {self.mode!r}")
        if self.robot is not None and self.mode != "active":
            raise ValueError(
                f"--robot.type={self.robot.type} records on real hardware in --mode=active only; for passive "
                "teleoperated demos use lerobot-record"
            )
        if self.mode == "active" and self.dataset.root is None:
            raise ValueError("--mode=active needs --dataset.root (the demos folder to append to)")
        if self.dart_noise_std < 0:
            raise ValueError(f"dart_noise_std must be >= 0, got {self.dart_noise_std}")
        if self.dataset.num_episodes < 1:
            raise ValueError(f"dataset.num_episodes must be >= 1, got {self.dataset.num_episodes}")

    @classmethod
    def __get_path_fields__(cls) -> list[str]:
        return ["policy", "judge"]


def record(cfg: SafariRecordConfig) -> Path:
    if cfg.mode == "active":
        return record_active(cfg)
    env_cfg = cfg.env
    task = cfg.dataset.single_task or make_task_description(env_cfg)
    if cfg.resume:
        if cfg.dataset.root is None or not Path(cfg.dataset.root).exists():
            raise FileNotFoundError(f"--resume=true needs an existing --dataset.root, got {cfg.dataset.root}")
        recorder = DurableRecorder.resume(cfg.dataset.repo_id, cfg.dataset.root, env_cfg)
        used = recorder.recorded_seeds()
        start = max(cfg.seed, max(used) + 1) if used else cfg.seed
    else:
        recorder = DurableRecorder.create(cfg.dataset.repo_id, cfg.dataset.root, env_cfg, cfg.dataset.video)
        start = cfg.seed
    seeds = range(start, TEST_SEED_START) if start < TEST_SEED_START else range(start, 2**31 - 1)
    live = make_live_view(cfg.display_data, cfg.display_save_path, f"safari_record_{cfg.mode}")
    try:
        summary = record_expert_episodes(
            env_cfg,
            recorder,
            make_expert(env_cfg.type),
            cfg.dataset.num_episodes,
            seeds=seeds,
            task=task,
            mode=cfg.mode,
            dart_noise_std=cfg.dart_noise_std,
            live=live,
        )
    finally:
        recorder.close()
        if live is not None:
            live.close()
    print(
        f"Recorded {summary.saved} {cfg.mode} episodes to {recorder.root} ({recorder.num_episodes} in total; "
        f"expert success {summary.expert_success_rate:.0%} over {len(summary.episodes)} tries)"
    )
    details = {
        "env": env_cfg.type, "episodes": recorder.num_episodes, "expert success": f"{summary.expert_success_rate:.0%}",
        **({"DART noise std": cfg.dart_noise_std} if cfg.mode == "dart" else {}),
    }  # fmt: skip
    description = dataset_description(cfg.mode, details)
    write_dataset_card(recorder.dataset, description, cfg.dataset.tags)
    if cfg.dataset.push_to_hub:
        push_dataset(recorder.dataset, description, cfg.dataset.tags, cfg.dataset.private)
    return recorder.root


def record_active(cfg: SafariRecordConfig) -> Path:
    """The active phase in a sim (scripted expert) or on hardware (a human with a LeRobot teleoperator)."""
    root = Path(cfg.dataset.root)
    output_dir = Path(cfg.active.output_dir) if cfg.active.output_dir else root.parent / f"{root.name}_active"
    if cfg.guard.path:
        use_guard(cfg)
    config = cfg.judge or cfg.policy or SafariConfig(device="cpu")
    pretrained = (
        load_bundle_from_policy_path(config.pretrained_path, config) if config.pretrained_path else None
    )
    hardware = cfg.robot is not None
    if hardware:
        robot, teleop, episodes, frames, fps = hardware_devices(cfg, root)
        task = cfg.dataset.single_task or "SAFARI active demonstrations"
    else:
        from lerobot_safari.record.sim_devices import make_sim_devices

        robot, teleop, episodes = make_sim_devices(cfg.env, recovery_steps=cfg.active.recovery_steps)
        frames, fps = SimFrames(cfg.env, cfg.dataset.video), None
        task = cfg.dataset.single_task or make_task_description(cfg.env)
    try:
        demos = open_demos(cfg.dataset.repo_id, root, cfg.env, cfg.dataset.video, frames.features, output_dir,
                           cfg.active.initial_demos, cfg.seed, task)  # fmt: skip
        live = make_live_view(cfg.display_data, cfg.display_save_path, "safari_record_active")
        session = ActiveSession(
            config=config,
            active=cfg.active,
            demos=demos,
            repo_id=cfg.dataset.repo_id,
            devices=Devices(robot, teleop, episodes, frames, task, fps, live),
            seed=cfg.seed,
            num_demos=cfg.dataset.num_episodes,
            output_dir=output_dir,
            pretrained=pretrained,
            resume=cfg.resume,
            actor=load_actor(cfg.actor.path, frames.features) if cfg.actor.path else None,
            env_cfg=None if hardware else cfg.env,
        )
        try:
            summary = run_active(session)
        finally:
            demos.close()
            if live is not None:
                live.close()
    finally:
        robot.disconnect()
        teleop.disconnect()
        if hasattr(episodes, "close"):
            episodes.close()
    report = summary.report()
    (output_dir / "summary.json").write_text(json.dumps(report, indent=2))
    print(
        f"Active ({cfg.active.gate}): {summary.demos_added} robot-requested demos added to {root} "
        f"({demos.num_episodes} in total) over {summary.tries} episodes; {summary.no_query} never asked "
        f"(no demo spent), {summary.failed_takeovers} takeovers the expert did not finish; "
        f"{summary.expert_frames} expert frames"
        + (
            f" (+ {summary.labeled_frames} policy frames relabelled)"
            if cfg.active.prefix == "relabel"
            else ""
        )
        + f". Full episodes: {output_dir / 'rollouts'}"
    )
    details = {
        "gate": cfg.active.gate, "acting": f"{cfg.actor.path} (LeRobot policy)" if cfg.actor.path else cfg.active.actor, "initial (passive) demos": demos.num_episodes - summary.demos_added,
        "robot-requested demos": summary.demos_added, "active episodes": summary.tries,
        "episodes without a query": summary.no_query, "takeovers the expert did not finish": summary.failed_takeovers,
        "expert frames": summary.expert_frames, "retrain every": f"{cfg.active.retrain_every} demos",
        "frames before a takeover": "relabelled by the expert" if cfg.active.prefix == "relabel" else "dropped",
        "held-out (calibration) episodes": cfg.active.n_heldout, "full episodes": "<dataset>_rollouts (intervention, uncertainty)",
    }  # fmt: skip
    description = dataset_description("active", details)
    write_dataset_card(demos.dataset, description, cfg.dataset.tags)
    if cfg.dataset.push_to_hub:
        push_dataset(demos.dataset, description, cfg.dataset.tags, cfg.dataset.private)
    return root


def hardware_devices(cfg: SafariRecordConfig, root: Path):
    """(robot, teleoperator, episode control, frame layout, fps) of a real robot and a human expert."""
    from lerobot_safari.record.hardware import HardwareEpisodes, connect_devices
    from lerobot_safari.record.loop import RobotFrames

    if not root.exists():
        raise FileNotFoundError(f"{root} does not exist: record initial demos with lerobot-record first")
    if cfg.active.recovery_steps:
        raise ValueError(
            "--active.recovery_steps extends a sim's episode for the expert; on hardware the operator's "
            "takeover lasts until the episode key or --episode_time_s: leave it at 0"
        )
    robot, teleop = connect_devices(cfg.robot, cfg.teleop)
    frames = RobotFrames(robot, use_videos=cfg.dataset.video)
    episodes = HardwareEpisodes(cfg.fps, cfg.episode_time_s, cfg.reset_time_s, cfg.play_sounds)
    return robot, teleop, episodes, frames, cfg.fps


def use_guard(cfg: SafariRecordConfig) -> None:
    """--guard.path: the guard's actor (--actor.path), its judge (--judge.path) and its query threshold (else
    its stop threshold) as --active.query_threshold, unless given."""
    from lerobot.configs import PreTrainedConfig

    from lerobot_safari.modeling_safari_guard import guard_parts, resolve_folder

    if cfg.actor.path or cfg.judge is not None:
        raise ValueError("--guard.path brings its own actor and judge: drop --actor.path and --judge.path")
    folder = resolve_folder(cfg.guard.path)
    guard = PreTrainedConfig.from_pretrained(folder)
    if guard.type != "safari_guard":
        raise ValueError(
            f"--guard.path={cfg.guard.path} is a {guard.type!r} policy, not a safari-guard folder"
        )
    if guard.score != "u":
        raise ValueError(
            f"--guard.path={cfg.guard.path} stops on score {guard.score!r}; the active loop asks on u: write the "
            "guard with --score=u, or pass --actor.path and --judge.path"
        )
    actor, judge = guard_parts(folder, guard)
    cfg.actor.path = str(actor)
    cfg.judge = PreTrainedConfig.from_pretrained(judge)
    cfg.judge.pretrained_path = judge
    level = guard.query_threshold if guard.query_threshold is not None else guard.stop_threshold
    if cfg.active.query_threshold is None and level is not None:
        cfg.active.query_threshold = float(level)
        if cfg.active.retrain_every != 0:
            raise ValueError(
                f"--guard.path={cfg.guard.path}: its thresholds belong to its judge; retraining the judge "
                "(--active.retrain_every) would change u's scale under it: pass --active.retrain_every=0"
            )
    elif cfg.active.query_threshold is None:
        logging.warning(
            "%s has no calibrated stop threshold (safari-guard --validation_episodes): the judge's own query "
            "threshold applies",
            cfg.guard.path,
        )


def load_actor(path: str, features: dict):
    """A pretrained LeRobot policy (folder or Hub id) as the acting part: (policy, preprocessor, postprocessor);
    its inputs must be among the robot's features."""
    from lerobot_safari.modeling_safari_guard import load_part, resolve_folder

    actor = load_part(resolve_folder(path))
    missing = sorted(set(actor[0].config.input_features) - set(features))
    if missing:
        raise ValueError(
            f"--actor.path={path} reads {missing}, which the robot does not record ({sorted(features)}); for the "
            "SAFARI sims, ACT and diffusion need --env.obs_layout=split"
        )
    return actor


def make_task_description(env_cfg: EnvConfig) -> str:
    env = make_env(env_cfg)
    try:
        return task_description(env_cfg, env)
    finally:
        env.close()


@parser.wrap()
def record_cli(cfg: SafariRecordConfig) -> None:
    record(cfg)


def main() -> None:
    run_cli("safari-record", record_cli)


if __name__ == "__main__":
    main()
