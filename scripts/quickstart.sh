#!/usr/bin/env bash
# The main job: sets up the machine, builds olx in release mode and runs the quick-start
# experiment — Markovian and non-Markovian Push-T demos, one T_o = 2 Diffusion Policy trained
# on each, a T_exec sweep — writing the table and the success-horizon plot to
# results/quickstart/. Extra arguments go to the quick start (e.g. --print-config, --set k=v).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
cargo run --release --bin olx -- quickstart "$@"
