#!/usr/bin/env bash
# The test suite's time on a clean clone (issue 31, BENCHMARKS.md "Test suite").
#
#   benchmarks/bench_suite.sh COMMIT LABEL [ROUNDS]
#
# Clones this repository at COMMIT into ../suite-LABEL (beside ../shared, so the real-data tests
# run), installs it as .ci/run does (a fresh venv, npm ci; timed), then runs the README's test
# command ROUNDS times (default 3) and prints each round's wall time, its CPU time (user + system, the
# tests' processes included), exit status and pytest's summary line; the 25 slowest tests of round K
# are in /tmp/suite-LABEL-K.log. A clone already there at COMMIT is run again, not made again, so
# that two versions' rounds can take turns (ROUNDS 1, alternately). Needs an X display ($DISPLAY,
# e.g. Xvfb :99 -screen 0 1920x1080x24) and the system packages .ci/run installs.
set -u
commit=$1; label=$2; rounds=${3:-3}
repo=$(git -C "$(dirname "$0")" rev-parse --show-toplevel)
dir=$(dirname "$repo")/suite-$label
want=$(git -C "$repo" rev-parse "$commit") || exit 1
if [ -x "$dir/.venv/bin/python" ] && [ "$(git -C "$dir" rev-parse HEAD 2>/dev/null)" = "$want" ] \
   && [ -z "$(git -C "$dir" status --porcelain --untracked-files=no)" ]; then
  cd "$dir" && echo "$label: the clone at $commit is there, run again"
else
  rm -rf "$dir"; git clone -q "$repo" "$dir" && cd "$dir" && git checkout -q "$commit" || exit 1
  t0=$(date +%s)
  python3 -m venv .venv && .venv/bin/python -m pip install -q --upgrade pip && .venv/bin/python -m pip install -q -e '.[test]' \
    && NODE_EXTRA_CA_CERTS=${NODE_EXTRA_CA_CERTS:-/etc/ssl/certs/ca-certificates.crt} \
       npm ci --prefix experiment/online/web --no-audit --no-fund --loglevel=error >/dev/null || exit 1
  echo "$label install: $(( $(date +%s) - t0 )) s"
fi
TIMEFORMAT='%R %U %S'
for r in $(seq "$rounds"); do
  rm -rf "/tmp/pytest-of-$(id -un)"
  took=$( { time CI=true .venv/bin/python -m pytest -q -p no:cacheprovider --durations=25 \
            > "/tmp/suite-$label-$r.log" 2>&1; } 2>&1 )
  rc=$?
  read -r wall user sys <<< "$took"
  echo "$label round $r: $wall s, CPU $(python3 -c "print(round($user + $sys, 1))") s, rc=$rc $(tail -1 "/tmp/suite-$label-$r.log")"
done
