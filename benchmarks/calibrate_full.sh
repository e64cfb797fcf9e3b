#!/usr/bin/env bash
# The full-length calibration runs: every registered case (pidm_bench.calibration entry
# points) at its published length against its literature value, the table printed and
# written to the file given (default calibration.md). About 35 CPU-s on one core in all
# (the Lorenz-63 cases about 20); `--case PREFIX` (repeatable) runs some only, e.g.
#
#     bash benchmarks/calibrate_full.sh /tmp/calibration.md --case sakov2012-l63/
#
# Run from the repository root; exits 1 when a case falls outside its band.
set -euo pipefail
out="${1:-calibration.md}"
shift || true
exec nice -n 10 python -m pidm_bench calibrate --out "$out" "$@"
