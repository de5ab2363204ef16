#!/usr/bin/env bash
# Runs every test of the workspace: the packages' tests through colcon, the
# cross-package system tests of test/ through pytest (their JUnit file lands in
# build/ where colcon test-result finds it), then gates on
# `colcon test-result --verbose` (`colcon test` alone exits 0 on failures).
set -uo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh || exit 1
rc=0
# Settle the compiled-kernel cache in one process first: importing these checks the
# cache against the sources and drops stale entries, which must not happen while the
# parallel test processes below load the same entries.
python -c 'import sea_plant_sim.params, sea_diagnosis.runner' || rc=$?
rm -rf build/_system_tests
colcon test --parallel-workers 2 --event-handlers console_direct- console_cohesion+ summary+ \
  --pytest-args -p no:cacheprovider || rc=$?
mkdir -p build/_system_tests
# The system tests run real processes whose timing depends on DDS discovery and the
# machine's load (docs/reliability.md, "DDS timing"): a failure is run again once
# (pytest-rerunfailures, a colcon-core dependency) and reported as a rerun in the
# summary, by name (-rR), with its first failure printed in full (test/conftest.py);
# a test that fails twice fails the run.
python -m pytest test -p no:cacheprovider --junitxml=build/_system_tests/pytest.xml -q \
  --reruns 1 --reruns-delay 2 -rfER \
  || rc=$?
colcon test-result --verbose || rc=$?
exit $rc
