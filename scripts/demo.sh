#!/usr/bin/env bash
# Set up (if needed) and run the paper's single-cylinder scenario: writes
# runs/single_cylinder/{recording.mcap, summary.json, trajectory.csv, trajectory.png}, replacing
# the previous demo's files there (--force). Extra arguments go to
# `hector run` (e.g. --seed 3 --set vision.gain=10).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/hector run scenarios/single_cylinder.yaml --out runs/single_cylinder --force "$@"
