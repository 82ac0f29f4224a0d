#!/usr/bin/env bash
# From demos to a guarded ACT, in plain commands (pick-place, starts perturbed by 10 random actions):
# record split-layout demos, train a small ACT and a SAFARI judge, write the guard calibrated on the ACT's own
# validation rollouts, run the ACT alone and guarded through unpatched lerobot-eval on the same 50 test starts,
# and report what the stop caught. About 5 minutes on 2 CPU cores.
#
#   scripts/guard_walkthrough.sh [OUT]        # default OUT=outputs/walkthrough (must not exist yet)
#
# Every command below is a user's command as written; the ACT is sized for a CPU (docs/guard.md) and trained, like
# the judge, by safari-train (lerobot-train's flags and output folder, its loader's frames read once).
set -euo pipefail
OUT=${1:-outputs/walkthrough}
HERE=$(cd "$(dirname "$0")/.." && pwd)
[ -x "$HERE/.venv/bin/safari-record" ] && export PATH="$HERE/.venv/bin:$PATH"
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1
if [ -e "$OUT" ]; then echo "guard_walkthrough: $OUT exists: pass another folder" >&2; exit 1; fi
mkdir -p "$OUT"
TASK=(--env.type=safari_fetch_pick_place --env.obs_layout=split --env.perturb_steps=10)

# 1. 40 expert demos, the robot's proprioception in observation.state, objects and goal in environment_state
safari-record --env.type=safari_fetch_pick_place --env.obs_layout=split --dataset.repo_id=local/pp_split \
    --dataset.root="$OUT/demos" --dataset.num_episodes=40

# 2. a small ACT (environment_state normalized: ACT's default mapping has no ENV entry) and a SAFARI judge
safari-train --policy.type=act --policy.dim_model=64 --policy.dim_feedforward=256 --policy.n_heads=4 \
    --policy.n_encoder_layers=1 --policy.n_decoder_layers=1 --policy.use_vae=false --policy.chunk_size=10 \
    --policy.n_action_steps=1 --policy.optimizer_lr=3e-4 \
    --policy.normalization_mapping='{"VISUAL": "MEAN_STD", "STATE": "MEAN_STD", "ENV": "MEAN_STD", "ACTION": "MEAN_STD"}' \
    --dataset.repo_id=local/pp_split --dataset.root="$OUT/demos" --output_dir="$OUT/act" --steps=4000 \
    --batch_size=64 --num_workers=0 --seed=0 --policy.device=cpu --policy.push_to_hub=false
safari-train --policy.type=safari --dataset.repo_id=local/pp_split --dataset.root="$OUT/demos" \
    --dataset.eval_split=0.1 --output_dir="$OUT/judge" --steps=5000 --batch_size=64 --num_workers=0 --seed=0 \
    --policy.device=cpu --policy.push_to_hub=false
safari-calibrate --policy_path="$OUT/judge/checkpoints/last/pretrained_model"

# 3. the guard: the stop level from 50 validation rollouts of this ACT (starts 3000..3049)
safari-guard --actor.path="$OUT/act/checkpoints/last/pretrained_model" \
    --judge.path="$OUT/judge/checkpoints/last/pretrained_model" --output_dir="$OUT/guarded" "${TASK[@]}" \
    --validation_episodes=50 --false_stop_rate=0.1 > "$OUT/guard.json"

# 4. unpatched lerobot-eval, the ACT alone and guarded, on the same 50 test starts (1000..1049)
for run in act guarded; do
    policy="$OUT/guarded"; [ "$run" = act ] && policy="$OUT/act/checkpoints/last/pretrained_model"
    lerobot-eval --policy.path="$policy" "${TASK[@]}" --eval.n_episodes=50 --eval.batch_size=10 \
        --policy.device=cpu --output_dir="$OUT/eval_$run" > "$OUT/eval_$run.log" 2>&1
done

# 5. what the stop would have caught on those 50 starts: the ACT alone, u replayed against the guard's levels
safari-report --guard.path="$OUT/guarded" "${TASK[@]}" --n_episodes=50 --seed=1000 --output_dir="$OUT/report"

python - "$OUT" <<'EOF'
import json, sys
out = sys.argv[1]
alone, guarded = (json.load(open(f"{out}/eval_{r}/eval_info.json"))["overall"]["pc_success"] for r in ("act", "guarded"))
s = json.load(open(f"{out}/report/report.json"))["summary"]
print(f"lerobot-eval, 50 test starts: ACT alone {alone:.0f} % solved, guarded {guarded:.0f} % solved")
caught, stopped = s["failures_caught"], s["successes_stopped"]
print(f"the stop fired in {caught['count']} of the ACT's {caught['n']} failures and {stopped['count']} of its "
      f"{stopped['n']} successes (safari-report, {out}/report/u_traces.png)")
EOF
