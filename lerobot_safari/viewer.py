"""The judge in LeRobot's own viewer: while `lerobot-rollout --display_data=true` (or any LeRobot command that started
rerun) runs a guarded policy, each step's u, the query and stop levels and the stop flag go to the same rerun
recording as LeRobot's observation and action streams, under `safari/`. A guard that stops on another score
logs that score under its own name in place of `safari/u` (`safari/learned`: the learned judge's failure
log-odds, `safari/intent`, ...), so the plot never calls a log-odds u.

Nothing is imported or logged unless the process already started a rerun recording (LeRobot's `init_rerun`), so a
guard costs nothing more in lerobot-eval, training or a deploy without a viewer.
"""

import math
import sys

import torch

ENTITIES = ("safari/u", "safari/query_level", "safari/stop_level", "safari/stop")  # a u guard's: see above


def active_recording():
    """The rerun recording this thread logs to (its own, else the process's: LeRobot's `init_rerun`), if anyone
    started one; else None."""
    rr = sys.modules.get("rerun")
    if rr is None:
        return None
    return rr.get_data_recording()


def log_verdict(
    uncertainty: torch.Tensor, query_level: float, stop_level: float, stopped: torch.Tensor, score: str = "u"
) -> bool:
    """One step of a single robot's verdict (batch of one) in the active rerun recording, the score under
    `safari/<score>`; False when there is no recording or the batch holds several episodes (lerobot-eval's vector
    envs: no viewer)."""
    recording = active_recording()
    if recording is None or uncertainty.numel() != 1:
        return False
    import rerun as rr

    values = {
        f"safari/{score}": float(uncertainty.reshape(-1)[0]),
        "safari/query_level": query_level,
        "safari/stop_level": stop_level,
        "safari/stop": float(bool(stopped.reshape(-1)[0])),
    }
    for entity, value in values.items():
        if math.isfinite(value):
            rr.log(entity, rr.Scalars(value), recording=recording)
    return True
