# Issue #41's fresh test of robot-gated DAgger on safari_fetch_pick_place
# (docs/results/judge_fresh/dagger/safari_fetch_pick_place/):
# seeds 10-19, never run before (their own demos, active, validation and test starts), the rule chosen so far
# (gate_threshold validation_frames); the task's settings, arms and actor as configs/dagger_pick_place.yaml.
#   safari-experiment --config_path=configs/dagger_fresh_pick_place.yaml
study: dagger
results_name: judge_fresh
first_seed: 10
n_seeds: 10
env:
  type: safari_fetch_pick_place
  perturb_steps: 10  # active and test episodes start after 10 random actions; initial demos from nominal ones
  obs_layout: split
n_demos: 10
n_heldout: 2
expert_frames: 300
