"""See SAFARI live: camera frames, u(s_t), the query and failure thresholds and query / stop events, per step,
in LeRobot's rerun viewer (`--display_data=true`, from `lerobot[viz]`), or into a rerun recording file
(`--display_save_path=run.rrd`, no viewer needed; open it later with `rerun run.rrd`).

Entity paths: `cameras/<key>` (images), `safari/u`, `safari/query_threshold`, `safari/failure_threshold`
(scalars), `safari/events` (text: "query at step 12 (u 3.1 > 2.4)", "stop ..."), `safari/expert_acting`.
"""

from pathlib import Path

import numpy as np


class LiveView:
    """One rerun recording for a whole run; episodes are told apart by the `episode` timeline."""

    def __init__(self, session_name: str = "safari", save_path: Path | None = None, ip: str | None = None,
                 port: int | None = None):  # fmt: skip
        from lerobot.utils.import_utils import require_package

        require_package("rerun-sdk", extra="viz", import_name="rerun")
        import rerun as rr

        self.rr = rr
        self.recording = rr.RecordingStream(session_name)
        if save_path is not None:
            Path(save_path).parent.mkdir(parents=True, exist_ok=True)
            self.recording.save(str(save_path))
        elif ip and port:
            self.recording.connect_grpc(url=f"rerun+http://{ip}:{port}/proxy")
        else:
            self.recording.spawn()
        self.episode = -1

    def start_episode(self, seed: int) -> None:
        self.episode += 1
        self.seed = seed

    def _time(self, step: int) -> None:
        self.recording.set_time("episode", sequence=self.episode)
        self.recording.set_time("step", sequence=step)

    def log_step(
        self,
        step: int,
        uncertainty: float,
        query_threshold: float | None = None,
        failure_threshold: float | None = None,
        images: dict[str, np.ndarray] | None = None,
        expert_acting: bool | None = None,
    ) -> None:
        """One control step. images: HWC uint8 (or CHW float in [0, 1]) per camera key."""
        rr, rec = self.rr, self.recording
        self._time(step)
        for key, image in (images or {}).items():
            rec.log(f"cameras/{key}", rr.Image(as_hwc_uint8(image)))
        if np.isfinite(uncertainty):
            rec.log("safari/u", rr.Scalars(float(uncertainty)))
        for name, value in (("query_threshold", query_threshold), ("failure_threshold", failure_threshold)):
            if value is not None and np.isfinite(value):
                rec.log(f"safari/{name}", rr.Scalars(float(value)))
        if expert_acting is not None:
            rec.log("safari/expert_acting", rr.Scalars(float(expert_acting)))

    def log_event(self, step: int, text: str) -> None:
        self._time(step)
        self.recording.log(
            "safari/events", self.rr.TextLog(f"episode {self.episode} (seed {self.seed}): {text}")
        )

    def close(self) -> None:
        self.recording.flush()
        self.recording.disconnect()


def as_hwc_uint8(image) -> np.ndarray:
    array = np.asarray(image)
    if array.ndim == 3 and array.shape[0] in (1, 3) and array.shape[-1] not in (1, 3):
        array = array.transpose(1, 2, 0)
    if array.dtype != np.uint8:
        array = (np.clip(array, 0.0, 1.0) * 255).astype(np.uint8)
    return array


def make_live_view(display_data: bool, save_path: Path | None, session_name: str) -> LiveView | None:
    """A LiveView when asked for (`display_data` or a recording file), else None."""
    if not display_data and save_path is None:
        return None
    return LiveView(session_name, save_path=save_path)
