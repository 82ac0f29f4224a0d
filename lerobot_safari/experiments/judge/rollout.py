"""The actor's rollouts with every judge score at every step, and each failure's point of no return.

The actors run in lock-step over a batch of episodes, as lerobot-eval runs a policy (LeRobot's observation
mapping, the actor's own processors, chunks and `n_action_steps`). The point of no return of a failed episode
is the first handover step t from which the scripted expert, taking over after the actor's first t actions,
and from no later step either solves the task within the episode's own steps (`expert_budget`: the steps left,
as a robot stopped at t has them; a fixed `recovery_steps` past the horizon is the study's older rule): a
warning at step w is in time when w < t. Found by replaying the episode (the sims are deterministic).
"""

import dataclasses

import numpy as np
import torch
from lerobot.envs.configs import EnvConfig

from lerobot_safari.envs.experts import make_expert
from lerobot_safari.envs.factory import env_success, make_env
from lerobot_safari.evaluation import GymEpisode, lerobot_batch, lockstep_rollouts
from lerobot_safari.experiments.judge.scores import SCORES, judge_scores
from lerobot_safari.modeling_safari import SafariPolicy


@torch.no_grad()
def scored_rollouts(
    actor,
    judge: SafariPolicy | None,
    judge_pre,
    train_states: torch.Tensor | None,
    env_cfg: EnvConfig,
    seeds: list[int],
    envs: list | None = None,
    rnd=None,
    spread_samples: int = 0,
) -> list[dict]:
    """One episode per seed (`evaluation.lockstep_rollouts`): success, length, the executed raw actions and every
    score of every step (none without a judge: the actor alone). `actor`: a `record.roles` actor (`act_batch`);
    `envs`: envs of `env_cfg` to reuse (at least one per seed; the caller closes them), else made here; `rnd`:
    the rnd score's networks (`judge.RandomNetworkDistillation`; None: rnd is NaN); `spread_samples`: the chunks
    the actor samples per step for chunk_spread (`Actor.sample_chunks`, seeded by the step; 0: chunk_spread is
    NaN)."""
    own = envs is None
    envs = [make_env(env_cfg) for _ in seeds] if own else envs[: len(seeds)]
    results = [
        {"seed": s, "success": False, "length": 0, "actions": [], "scores": {k: [] for k in SCORES}}
        for s in seeds
    ]

    previous = {"intent": None}  # the actor's chunks of the step before (chunk_shift)

    def act(observations: list[dict], step: int, running):
        batch = lerobot_batch(observations)
        state, scores = None, {}
        if judge is not None:
            state = judge.current_state(judge_pre({k: batch[k] for k in judge.config.input_features}))
        action, intent = actor.act_batch(batch, state)
        if judge is not None:
            samples = actor.sample_chunks(batch, spread_samples, step) if spread_samples else None
            scored = judge_scores(
                judge, state, action, intent, train_states, previous["intent"], rnd, samples
            )
            scores = {k: v.numpy() for k, v in scored.items()}
        previous["intent"] = intent
        action = action.numpy()
        for i in running.nonzero()[0]:
            for k in scores:
                results[i]["scores"][k].append(float(scores[k][i]))
            results[i]["actions"].append(action[i].copy())
        return action, None

    actor.reset()
    try:
        outcomes = lockstep_rollouts([GymEpisode(env, env_cfg) for env in envs], seeds, act)
    finally:
        for env in envs if own else []:
            env.close()
    for result, outcome in zip(results, outcomes, strict=True):
        result["success"], result["length"] = outcome.success, outcome.length
    return results


def expert_budget(env_cfg: EnvConfig, t: int, recovery_steps: int | None) -> int:
    """The expert's steps when it takes over after the actor's first t actions: the episode's own steps left
    (`recovery_steps` None), or a fixed `recovery_steps` that may run past the episode's horizon."""
    return env_cfg.episode_length - t if recovery_steps is None else recovery_steps


def expert_recovers(
    env, env_type: str, expert, seed: int, actions: list[np.ndarray], t: int, budget: int
) -> bool:
    """Whether the expert, taking over after the first t actions of an episode, solves it in `budget` steps."""
    observation, _ = env.reset(seed=seed)
    for action in actions[:t]:
        observation, _, terminated, _, info = env.step(action)
        if terminated:
            return env_success(env_type, info)
    expert.reset()
    for _ in range(budget):
        observation, _, terminated, truncated, info = env.step(expert.act(observation, env.unwrapped))
        if env_success(env_type, info):
            return True
        if terminated or truncated:
            return False
    return False


def point_of_no_return(
    env_cfg: EnvConfig, seed: int, actions: list[np.ndarray], recovery_steps: int | None = None, env=None
) -> int | None:
    """The first handover step t (0..len(actions)) from which the expert recovers from no later handover either,
    or None when it recovers from the episode's last state (no point of no return reached: with the episode's
    own steps as the budget only an episode cut short can be so). A backward scan: recoverability need not be
    monotone along an episode (the expert may fail from an awkward state it recovers from later), and the first
    failed handover alone would call transient trouble the point of no return. `recovery_steps`: see
    `expert_budget`. `env`: a `replay_env(env_cfg, recovery_steps, len(actions))` to reuse."""
    own = env is None
    env = replay_env(env_cfg, recovery_steps, len(actions)) if own else env
    expert = make_expert(env_cfg.type)
    try:
        t = len(actions)
        while t >= 0 and not expert_recovers(
            env, env_cfg.type, expert, seed, actions, t, expert_budget(env_cfg, t, recovery_steps)
        ):
            t -= 1
        return None if t == len(actions) else t + 1
    finally:
        if own:
            env.close()


def replay_env(env_cfg: EnvConfig, recovery_steps: int | None, n_actions: int | None = None):
    """An env of `env_cfg` long enough for a replay of up to `n_actions` (default: the horizon) actions plus
    the expert's budget (`expert_budget`): the episode's own length when the budget is the steps left."""
    if recovery_steps is None:
        return make_env(env_cfg)
    n_actions = env_cfg.episode_length if n_actions is None else n_actions
    return make_env(dataclasses.replace(env_cfg, episode_length=n_actions + recovery_steps))
