"""The judge study (issue: SAFARI as the judge of any LeRobot policy): a LeRobot actor (ACT) acts on a SAFARI
sim, a SAFARI judge trained on the same demonstrations scores every step, and each score is measured as a
predictor of the actor's failure (AUROC, at matched horizons, the conformal stop and its warning lead).

    config.py   JudgeStudyConfig (configs/judge_pick_place.yaml)
    actor.py    a LeRobot policy trained in-process as lerobot-train trains it
    scores.py   the judge's scores of a foreign actor, batched over episodes
    rollout.py  the actor's scored rollouts and each failure's point of no return (the expert can no longer
                recover)
    report.py   per-seed metrics from the stored traces, the table, the figure
    run.py      per seed (resumable): demos, actor, judge, rollouts, traces
    dagger.py   robot-gated DAgger for the actor: judge-gated vs random takeovers, ZERO and PL at equal expert
                frames, the actor fine-tuned from its checkpoint (configs/dagger_pick_place.yaml)
"""

from lerobot_safari.experiments.judge.config import JudgeStudyConfig
from lerobot_safari.experiments.judge.run import run_judge_study

__all__ = ["JudgeStudyConfig", "run_judge_study"]
