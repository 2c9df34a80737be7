#!/usr/bin/env bash
# Run the whole test suite under a virtual X screen (PsychoPy needs a real window), in
# EMBRYO_TEST_WORKERS processes at once (default 2; 0 runs it in this one, as -s needs), each
# with its own X screen and home (tests/conftest.py), whole test modules to one process.
# pytest's "no tests collected" (exit 5) is a failure here, like any other non-zero exit; the
# slowest tests are listed at the end, to keep the suite within its time.
set -uo pipefail
cd "$(dirname "$0")/.."
home=$(mktemp -d)
trap 'rm -rf "$home"' EXIT
# PsychoPy writes ~/.psychopy3 and edits PATH when imported: give it a throwaway home.
HOME="$home" PSYCHOPYNOPACKAGES=1 xvfb-run -a -s '-screen 0 1280x1024x24 -nolisten tcp' \
  .venv/bin/python -m pytest -n "${EMBRYO_TEST_WORKERS:-2}" --dist loadscope --durations=15 "$@"
status=$?
if [ "$status" -eq 5 ]; then
  echo "test.sh: pytest collected no tests; that is a failure" >&2
  exit 1
fi
exit "$status"
