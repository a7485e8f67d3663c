#!/usr/bin/env bash
# The ROS 2 node and launch tests (test/test_ros_*.py) against a real ROS 2 Jazzy: rclpy,
# launch_testing and ros2_control's mock hardware, built from ../shared/ros2-jazzy (next to the
# repository) when it is there. Builds that stack with --with-rosbag2 (ros2_control and rosbag2
# too; cached: returns at once once built), installs the package's test dependencies into its
# venv, builds the package with colcon in a scratch workspace and runs each test module in its
# own pytest process on its own
# DDS domain (ROS_DOMAIN_ID from ROS_TEST_DOMAIN_BASE, default 80, upwards) with
# ROS_PYTHON_CHECK_FIELDS=1. Prints one pytest-style summary line; exits non-zero on a failure.
#   bash scripts/run_ros_tests.sh [test/test_ros_foo.py ...] [pytest options]
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# ../shared/ros2-jazzy next to the repository (for a git worktree: next to its main checkout),
# or ROS2_JAZZY_SOURCES.
ros_src="${ROS2_JAZZY_SOURCES:-$repo/../shared/ros2-jazzy}"
if [ ! -f "$ros_src/build.sh" ] && common="$(git -C "$repo" rev-parse --path-format=absolute \
    --git-common-dir 2>/dev/null)"; then
  ros_src="$(dirname "$common")/../shared/ros2-jazzy"
fi
if [ ! -f "$ros_src/build.sh" ]; then
  echo "no ROS 2 Jazzy sources in ../shared/ros2-jazzy: the ROS tests were not run"
  exit 0
fi
ros_src="$(cd "$ros_src" && pwd)"
built="$(bash "$ros_src/build.sh" --with-rosbag2)" || { printf '%s\n' "$built"; exit 1; }
prefix="$(printf '%s\n' "$built" | sed -n 's/.*source \(.*\)\/env\.sh.*/\1/p' | head -n 1)"
if [ ! -f "$prefix/env.sh" ]; then
  printf '%s\n' "$built"
  echo "build.sh did not name its env.sh" >&2
  exit 1
fi
# shellcheck disable=SC1091
source "$prefix/env.sh"
python -m pip install --quiet --disable-pip-version-check -r "$repo/requirements-test.txt" \
  -c "$ros_src/requirements.txt" 2>&1 | { grep -v "^WARNING: Location '.*' is ignored" || true; }
[ "${PIPESTATUS[0]}" -eq 0 ] || exit 1

ws="$(mktemp -d "${TMPDIR:-/tmp}/joint_limits_qp_ros_ws.XXXXXX")"
trap 'rm -rf "$ws"' EXIT
mkdir -p "$ws/src"
ln -s "$repo" "$ws/src/joint_limits_qp"
if ! (cd "$ws" && colcon build --symlink-install --packages-select joint_limits_qp \
        --event-handlers console_cohesion- summary- status- > "$ws/colcon.log" 2>&1); then
  tail -30 "$ws/colcon.log"
  echo "colcon build of joint_limits_qp failed" >&2
  exit 1
fi
set +u   # colcon's setup scripts read unset variables
# shellcheck disable=SC1091
source "$ws/install/local_setup.bash"
set -u
export ROS_PYTHON_CHECK_FIELDS=1
export JOINT_LIMITS_QP_DRIVER_VIEW_REPORT="$ws/driver_view.jsonl"

cd "$repo"
base="${ROS_TEST_DOMAIN_BASE:-80}"
# Arguments that name test modules (test/test_ros_foo.py, optionally ::a_test) select those
# modules; the others go to every module's pytest run.
modules=()
options=()
for argument in "$@"; do
  if [ -f "${argument%%::*}" ] && [[ "${argument%%::*}" == *test_ros_*.py ]]; then
    modules+=("$argument")
  else
    options+=("$argument")
  fi
done
if [ "${#modules[@]}" -eq 0 ]; then
  mapfile -t modules < <(ls test/test_ros_*.py)
fi
status=0
start=$SECONDS
for i in "${!modules[@]}"; do
  module="${modules[$i]}"
  domain=$((base + i))
  if [ "$domain" -gt 101 ]; then
    echo "ROS_TEST_DOMAIN_BASE=$base leaves no domain <= 101 for $module" >&2
    exit 1
  fi
  echo "== $module (ROS_DOMAIN_ID=$domain)"
  # Exit code 5 is "no tests collected": a module whose tests an option such as -k deselects.
  ROS_DOMAIN_ID="$domain" python -m pytest -q -p no:cacheprovider -rfEs \
      --junitxml="$ws/junit_$i.xml" "$module" ${options[@]+"${options[@]}"} || {
        code=$?; [ "$code" -eq 5 ] || status=1; }
done
if [ -f "$JOINT_LIMITS_QP_DRIVER_VIEW_REPORT" ]; then
  python - "$JOINT_LIMITS_QP_DRIVER_VIEW_REPORT" <<'PY'
import json
import sys

for line in open(sys.argv[1]):
    v = json.loads(line)
    print(f"driver view on the mock ({v['trigger']} trigger, controller manager real-time: "
          f"{v['realtime']}): {v['samples']} updates, {v['steps_over']} over dq_max dt, "
          f"{v['share_second_differences_over']:.1f} % over ddq_max dt^2 (worst "
          f"{v['worst_second_difference_ratio']:.0f}x), {v['held_while_moving']} without a new "
          f"command, {v['gaps']} joint states lost")
PY
fi
python - "$ws" $((SECONDS - start)) "$status" <<'PY'
import glob
import sys
import xml.etree.ElementTree as ET

counts = dict(passed=0, failed=0, errors=0, skipped=0)
for path in glob.glob(f'{sys.argv[1]}/junit_*.xml'):
    for suite in ET.parse(path).getroot().iter('testsuite'):
        tests, failures, errors, skipped = (int(suite.get(k, 0)) for k in (
            'tests', 'failures', 'errors', 'skipped'))
        counts['passed'] += tests - failures - errors - skipped
        counts['failed'] += failures
        counts['errors'] += errors
        counts['skipped'] += skipped
if sys.argv[3] != '0' and not (counts['failed'] or counts['errors']):
    counts['errors'] += 1    # a test process failed without a failing test (a crash)
# The plain closing line CI reads: 'ros: N passed, N failed[, N skipped]'.
line = f"ros: {counts['passed']} passed, {counts['failed'] + counts['errors']} failed"
if counts['skipped']:
    line += f", {counts['skipped']} skipped"
print(f'ROS node and launch tests, {sys.argv[2]} s:')
print(line)
PY
exit "$status"
