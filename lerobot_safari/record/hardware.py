"""The record loop on real hardware: any LeRobot robot with any LeRobot teleoperator as the expert.

The operator resets the scene between episodes (and presses the right arrow, or `n`, when ready); when the
robot asks for help the operator is told on the console and aloud (LeRobot's `log_say`), takes over with
the teleoperator, and presses the right arrow (or `n`) when the task is done. The same key while the robot
still acts says that the robot solved the task by itself; an episode that times out without it is a failure
(with `--active.miss_decay` < 1, a failure without a query lowers the query threshold). `Esc` (or `q`) stops.
"""

import logging
import time

from lerobot.utils.utils import log_say


def connect_devices(robot_cfg, teleop_cfg):
    """Build and connect a LeRobot robot and teleoperator from their configs (`--robot.type=...`,
    `--teleop.type=...`); a missing device or driver is a clear error naming the device."""
    from lerobot.robots import make_robot_from_config
    from lerobot.teleoperators import make_teleoperator_from_config

    if teleop_cfg is None:
        raise ValueError(
            f"--robot.type={robot_cfg.type} needs a teleoperator for the expert: add --teleop.type=... "
            "(e.g. so101_leader)"
        )
    devices = []
    try:
        for kind, cfg, make in (
            ("teleoperator", teleop_cfg, make_teleoperator_from_config),
            ("robot", robot_cfg, make_robot_from_config),
        ):
            device = make(cfg)
            try:
                device.connect()
            except Exception as e:
                port = getattr(cfg, "port", None)
                where = f" on port {port!r}" if port else ""
                reason = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
                raise ConnectionError(
                    f"could not connect the {kind} ({cfg.type}){where}: {reason} Is it plugged in and powered, "
                    "and is the port right (`lerobot-find-port`)?"
                ) from e
            devices.append(device)
    except BaseException:
        for device in devices:
            device.disconnect()
        raise
    teleop, robot = devices
    return robot, teleop


class HardwareEpisodes:
    """Episode control next to a real robot: the operator resets the scene, ends a takeover with a key,
    and an episode lasts at most `episode_time_s`."""

    interactive = True

    def __init__(self, fps: int, episode_time_s: float, reset_time_s: float, play_sounds: bool = True):
        from lerobot.utils.keyboard_input import init_keyboard_listener

        self.fps, self.episode_time_s, self.reset_time_s = fps, episode_time_s, reset_time_s
        self.play_sounds = play_sounds
        self.listener, self.events = init_keyboard_listener()
        self._started = 0.0
        self._success = False

    def start(self, seed: int) -> None:
        log_say(f"Reset the scene for episode {seed}, then press the right arrow", self.play_sounds)
        deadline = time.perf_counter() + self.reset_time_s
        while time.perf_counter() < deadline and not self.events["exit_early"]:
            self._check_stop()
            time.sleep(0.05)
        self.events["exit_early"] = False
        self._started, self._success = time.perf_counter(), False

    def alert(self, query) -> None:
        log_say("The robot asks for help: please take over", self.play_sounds)
        logging.warning(
            "QUERY at step %d: u = %.3g > threshold %.3g. Take over with the teleoperator; press the right "
            "arrow (or n) when the task is done.",
            query.step,
            query.uncertainty,
            query.threshold,
        )

    def over(self, expert_acting: bool) -> bool:
        self._check_stop()
        if self.events["exit_early"]:  # the right arrow: the task is done, by the operator or by the robot
            self.events["exit_early"] = False
            self._success = True
            return True
        return time.perf_counter() - self._started > self.episode_time_s

    def succeeded(self) -> bool:
        return self._success

    def max_steps(self) -> int:
        return int(self.episode_time_s * self.fps)

    def _check_stop(self) -> None:
        if self.events["stop_recording"]:
            raise KeyboardInterrupt("recording stopped by the operator (Esc)")

    def close(self) -> None:
        if self.listener is not None:
            self.listener.stop()
