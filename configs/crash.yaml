# Crash safety: kill safari-record (passive, DART, active) at random moments and check every committed
# episode (docs/results/crash/).
#   safari-experiment --config_path=configs/crash.yaml
study: crash
modes: [passive, dart, active]
kills: 20
