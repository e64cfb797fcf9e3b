#!/usr/bin/env bash
# The official leaderboard run: every built-in method at the cpu profile on the paper's 10
# conditions and the 6 where its premises hold (N = 30), sandboxed, with the
# reconstructions saved and every model trained anew (--retrain: the fits are part of the
# cost, and the shipped checkpoints are checked against what this commit trains); the
# probabilistic sweep (the PIDM-DP family at K = 8 samples, N = 10); the reference-posterior
# study on Lorenz-63 and Rossler; the lambda ablation (N = 5 ID, on the networks just trained); the
# calibration against published twin experiments (leaderboard/calibration.md); the
# dynamics cards; then the
# leaderboard beside the paper's tables and the reproduction report, refusing records made
# from an uncommitted tree. The methods run as one pool of (method, system) tasks on 2
# workers, the expensive ones first, so no core idles while any method has a system left
# (pidm-dp before pure-ai and ddpm-prior, which load the network it trains). Finished
# trials are skipped, so this resumes where it stopped (a resumed run trains the models of
# its unfinished conditions again). It prints its wall time, each step's wall and CPU time
# (core-minutes), and the cost table.
# Usage: bash leaderboard/reproduce.sh [METHOD ...]   (default: all built-ins)
set -euo pipefail
cd "$(dirname "$0")/.."
methods=("$@")
[ ${#methods[@]} -gt 0 ] || methods=(pidm-dp gru-ode esn csdi sda pure-ai ddpm-prior 4dvar ienks-aug ienks enks-aug enks enkf-aug enkf cubic-spline linear-interp)

# CPU seconds the whole machine has spent busy (user, nice, system, irq, softirq in
# /proc/stat): the method workers run in sandboxes and pools whose usage bash's `times`
# never sees, so the steps are measured machine-wide; run it on an otherwise idle machine.
tick=$(getconf CLK_TCK)
busy_cpu() { awk -v t="$tick" '/^cpu / { print ($2 + $3 + $4 + $7 + $8) / t }' /proc/stat; }
now() { date +%s.%N; }

start=$(now)
cpu_start=$(busy_cpu)
rows=()
failed=()
step() {  # step LABEL COMMAND...: run it, time it, remember a failure and go on
  local label=$1; shift
  local t0 c0 t1 c1
  t0=$(now); c0=$(busy_cpu)
  "$@" || failed+=("$label")
  t1=$(now); c1=$(busy_cpu)
  rows+=("$(awk -v l="$label" -v w0="$t0" -v w1="$t1" -v c0="$c0" -v c1="$c1" \
    'BEGIN { printf "| %-13s | %10.1f | %14.1f |", l, (w1 - w0) / 60, (c1 - c0) / 60 }')")
}

both() {  # both COMMAND1 COMMAND2: run two single-process commands at once, one per core;
  # fails if either failed. Only for those: four busy processes on the two cores (the
  # ablation's and the dynamics' two workers each) took 7.0 min where one step after the
  # other takes 4.7 (measured at 1a9a784)
  bash -c "$1" & local first=$!
  local status=0
  bash -c "$2" || status=1
  wait "$first" || status=1
  return "$status"
}

step methods pidm-bench run --method "$(IFS=,; echo "${methods[*]}")" --system all,premise --split all --trials 30 \
  --profile cpu --results leaderboard/results --sandbox --save-reconstructions --workers 2 --quiet --retrain
# the probabilistic sweep: the PIDM-DP family drawing K = 8 samples per trial, 10 trials per
# condition, records apart from the leaderboard's (its CRPS, coverage and rank histograms are
# leaderboard_*_k8)
step samples pidm-bench run --method pidm-dp,pure-ai,ddpm-prior --system all --split all --trials 10 \
  --set posterior_samples=8 --profile cpu --results leaderboard/results/probabilistic --sandbox --workers 2 \
  --quiet
# the reference-posterior study: every method on the first 10 Lorenz-63 and Rossler trials of
# each split with its samples saved (the PIDM-DP family at K = 8), scored against the exact
# posterior where float64 resolves it (leaderboard/posterior_reference.md)
step posterior bash -c 'common="--system lorenz63,rossler --split all --trials 10 --profile cpu --sandbox --workers 2 --quiet
    --results leaderboard/results/posterior --save-samples --save-reconstructions"
  pidm-bench run --method pidm-dp,pure-ai,ddpm-prior --set posterior_samples=8 $common \
  && pidm-bench run --method "sda,csdi,gru-ode,esn,4dvar,ienks-aug,ienks,enks-aug,enks,enkf-aug,enkf,cubic-spline,linear-interp" $common \
  && pidm-bench posterior --results leaderboard/results/posterior --out leaderboard'
step ablation pidm-bench ablation --method pidm-dp --lambdas 0,0.5,1,2,5 --system all --split id --trials 5 \
  --profile cpu --results leaderboard/results --out leaderboard --sandbox --workers 2 --quiet
step calibrate bash benchmarks/calibrate_full.sh leaderboard/calibration.md
step dynamics pidm-bench dynamics --system all,premise --out leaderboard --workers 2
step render both \
  'pidm-bench leaderboard --results leaderboard/results --out leaderboard --reference pidm-dp --require-clean' \
  'pidm-bench tables --results leaderboard/results --out leaderboard --require-clean \
    && pidm-bench compare-paper --results leaderboard/results --out leaderboard --require-clean'

echo
echo "| step          | wall (min) | CPU (core-min) |"
echo "|---------------|-----------:|---------------:|"
printf '%s\n' "${rows[@]}"
echo
sed -n '/^| method/,/^$/p' leaderboard/leaderboard_cost.md
echo "Are the models this run trained the ones the package ships (byte for byte)?"
pidm-bench checkpoints compare
awk -v w0="$start" -v w1="$(now)" -v c="$(busy_cpu)" -v c0="$cpu_start" -v n="$(nproc)" \
  'BEGIN { printf "total: %.1f min wall on %d cores, %.1f core-min of CPU\n", (w1 - w0) / 60, n, (c - c0) / 60 }'
if [ ${#failed[@]} -gt 0 ]; then
  echo "steps with failures: ${failed[*]} (their records say why; rerun to retry)" >&2
  exit 1
fi
