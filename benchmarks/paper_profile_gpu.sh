#!/usr/bin/env bash
# pidm-dp and csdi at the `paper` profile (the paper's and the reference implementation's
# hyperparameters: the 2.9M-parameter U-Net, 80 epochs, the 1000-step guided DDPM sampler;
# CSDI's 4 layers of 64 channels on whole 1000-step windows, 100 samples) on one system, on one
# GPU, within 10 minutes: regenerates the system's training data, trains each method once,
# reconstructs the first TRIALS ID trials, and prints the leaderboard of that run.
#
# Usage: bash benchmarks/paper_profile_gpu.sh [SYSTEM] [TRIALS]     (default: lorenz63 10)
# On a lent device machine (the device tool): run(command="bash benchmarks/paper_profile_gpu.sh",
# timeout_s=600). Its image has torch but no pydantic: carry the wheels in .whl/ first
# (pip download --no-deps --only-binary=:all: -d .whl pydantic pydantic-core annotated-types
# typing-inspection; see the device README), they are installed from there.
#
# The one departure from the paper profile: CSDI's reference budget (200 epochs of whole
# windows) does not fit the 10 minutes, so its training stops at a wall-clock budget of
# CSDI_SECONDS (default 240; the profile's max_seconds) and the records say how many epochs ran.
set -euo pipefail
cd "$(dirname "$0")/.."
system=${1:-lorenz63}
trials=${2:-10}
out=${OUT:-/tmp/paper-profile}
mkdir -p "$out"
if ! python -c "import pydantic" 2>/dev/null; then
  python -m pip install --quiet --no-deps --no-index --find-links .whl \
    pydantic pydantic-core annotated-types typing-inspection
fi
python -c "import pidm_bench" 2>/dev/null || python -m pip install --quiet --no-deps --no-build-isolation -e .
python -c "import torch; assert torch.cuda.is_available(), 'no CUDA device'; print('GPU:', torch.cuda.get_device_name(0))"
export PIDM_BENCH_CACHE="$out/cache"
status=0
for method in pidm-dp csdi; do
  extra=()
  [ "$method" = csdi ] && extra=(--set "max_seconds=${CSDI_SECONDS:-240}")
  start=$(date +%s)
  python -m pidm_bench run --method "$method" --system "$system" --split id --trials "$trials" \
    --profile paper --device cuda --results "$out/results" --quiet "${extra[@]}" || status=1
  echo "$method: $(( $(date +%s) - start )) s wall (training data, fit and $trials trials)"
done
python -m pidm_bench leaderboard --results "$out/results" --profile paper --out "$out/board" --reference pidm-dp
cat "$out/board/leaderboard.md"
exit $status
