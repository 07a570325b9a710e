#!/usr/bin/env bash
# The main job: sets up the machine, builds olx in release mode and runs the quick start.
#
# The Push-T quick-start experiment (demos → training → T_exec sweep) is not wired up yet;
# until it is, the main job runs the Push-T Markovian expert over 200 seeded resets of both
# variants (success rates with 95% Wilson intervals) and renders the Push-T scene to a PNG.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
mkdir -p results/quickstart
cargo run --release --example pusht_expert -- 200 0
cargo run --release --example render_scene -- models/pusht.xml --camera overhead --out results/quickstart/pusht.png
