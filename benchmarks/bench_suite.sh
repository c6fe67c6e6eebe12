#!/usr/bin/env bash
# The test suite's time on a clean clone (issue 31, BENCHMARKS.md "Test suite").
#
#   benchmarks/bench_suite.sh COMMIT LABEL [ROUNDS]
#
# Clones this repository at COMMIT into ../suite-LABEL (beside ../shared, so the real-data tests
# run), installs it as .ci/run does (a fresh venv, npm ci; timed), then runs the README's test
# command ROUNDS times (default 3) and prints each round's wall time, exit status and pytest's summary
# line; the 25 slowest tests of round K are in /tmp/suite-LABEL-K.log. Needs an X display ($DISPLAY,
# e.g. Xvfb :99 -screen 0 1920x1080x24) and the system packages .ci/run installs.
set -u
commit=$1; label=$2; rounds=${3:-3}
repo=$(git -C "$(dirname "$0")" rev-parse --show-toplevel)
dir=$(dirname "$repo")/suite-$label
rm -rf "$dir"; git clone -q "$repo" "$dir" && cd "$dir" && git checkout -q "$commit" || exit 1
t0=$(date +%s)
python3 -m venv .venv && .venv/bin/python -m pip install -q --upgrade pip && .venv/bin/python -m pip install -q -e '.[test]' \
  && NODE_EXTRA_CA_CERTS=${NODE_EXTRA_CA_CERTS:-/etc/ssl/certs/ca-certificates.crt} \
     npm ci --prefix experiment/online/web --no-audit --no-fund --loglevel=error >/dev/null || exit 1
echo "$label install: $(( $(date +%s) - t0 )) s"
for r in $(seq "$rounds"); do
  rm -rf "/tmp/pytest-of-$(id -un)"
  t=$(date +%s.%N)
  CI=true .venv/bin/python -m pytest -q -p no:cacheprovider --durations=25 > "/tmp/suite-$label-$r.log" 2>&1
  rc=$?
  echo "$label round $r: $(python3 -c "print(round($(date +%s.%N) - $t, 1))") s rc=$rc $(tail -1 "/tmp/suite-$label-$r.log")"
done
