#!/usr/bin/env bash
# The official leaderboard run: every built-in method at the cpu profile on all 10
# conditions (N = 30), the lambda ablation (N = 5 ID), then the rendered leaderboard,
# the paper's tables and the reproduction report. Finished trials are skipped, so this resumes where it stopped.
# Usage: bash leaderboard/reproduce.sh [METHOD ...]   (default: all built-ins)
set -euo pipefail
cd "$(dirname "$0")/.."
methods=("$@")
[ ${#methods[@]} -gt 0 ] || methods=(linear-interp cubic-spline enkf enkf-aug enks esn gru-ode csdi pidm-dp pure-ai ddpm-prior)
for m in "${methods[@]}"; do
  pidm-bench run --method "$m" --system all --split all --trials 30 --profile cpu \
    --results leaderboard/results --sandbox --quiet
done
pidm-bench ablation --method pidm-dp --lambdas 0,0.5,1,2,5 --system all --split id --trials 5 \
  --profile cpu --results leaderboard/results --out leaderboard --sandbox --quiet
pidm-bench leaderboard --results leaderboard/results --out leaderboard --reference pidm-dp
pidm-bench tables --results leaderboard/results --out leaderboard
pidm-bench compare-paper --results leaderboard/results --out leaderboard
