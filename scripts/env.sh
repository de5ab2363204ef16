# shellcheck shell=bash
# Source this file from bash (`source scripts/env.sh`, from any directory): it
# creates (once) and activates the workspace's virtual environment, installs the
# pinned requirements when they are not installed, builds the colcon workspace
# when its sources changed since the last build, and sources its install tree.
#
# It leaves the calling shell as it was: its options (set -e, set -u,
# set -o pipefail, ...) and its working directory.  A failure prints what went
# wrong and returns a non-zero status; it never exits the shell.
#
# Settings (environment variables):
#   SEA_VENV            the virtual environment (default: .venv in the repository)
#   SEA_PYTHON          the interpreter that creates it (default: python3)
#   SEA_USE_SYSTEM_ROS  1 on a lab machine with ROS 2 Jazzy from apt, sourced first
#                       (`source /opt/ros/jazzy/setup.bash`): the venv is created with
#                       --system-site-packages and the ROS wheels are not installed
#   SEA_SKIP_BUILD      1: never build;  SEA_FORCE_BUILD  1: build even if up to date
# It also sets, unless already set: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST,
# RMW_IMPLEMENTATION=rmw_fastrtps_cpp and FASTRTPS_DEFAULT_PROFILES_FILE (the bench's
# Fast DDS profile, config/fastdds_profile.xml).

if [ -z "${BASH_VERSION:-}" ]; then
  echo "scripts/env.sh needs bash" >&2
  return 2 2>/dev/null || exit 2
fi
if [[ "${BASH_SOURCE[0]}" == "$0" ]]; then
  echo "scripts/env.sh must be sourced, not run: source scripts/env.sh" >&2
  exit 2
fi

# Exit 0 if every pinned requirement (name==version, markers honoured) is installed.
_sea_env_requirements_met() {
  python - "$1" "${SEA_USE_SYSTEM_ROS:-0}" <<'PY'
import sys
from importlib.metadata import PackageNotFoundError, version

try:
    from packaging.markers import Marker
except ImportError:
    sys.exit(1)
for line in open(sys.argv[1], encoding='utf8'):
    spec, _, marker = line.split('#', 1)[0].partition(';')
    name, pinned, wanted = spec.strip().partition('==')
    if not name or (marker.strip() and not Marker(marker.strip()).evaluate()):
        continue
    if sys.argv[2] == '1' and name.startswith('ros-'):
        continue
    try:
        if not pinned or version(name.strip()) != wanted.strip():
            sys.exit(1)
    except PackageNotFoundError:
        sys.exit(1)
PY
}

# Content hash of the workspace sources (tracked and new files under src/) and of
# what the build embeds (the venv's interpreter).
_sea_env_sources_hash() {
  (
    cd "$1" || exit 1
    if git rev-parse --is-inside-work-tree >/dev/null 2>&1; then
      git ls-files -z -co --exclude-standard -- src
    else
      find src -type f ! -path '*/__pycache__/*' -print0 | sort -z
    fi | xargs -0 -r sha256sum 2>/dev/null
    command -v python
  ) | sha256sum | cut -d' ' -f1
}

_sea_env_main() {
  local root venv req stamp want log
  root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)" || return 1
  export SEA_ROOT="$root"
  venv="${SEA_VENV:-$root/.venv}"
  if [[ ! -x "$venv/bin/python" ]]; then
    echo "[sea] creating virtual environment $venv"
    if [[ "${SEA_USE_SYSTEM_ROS:-0}" == 1 ]]; then
      "${SEA_PYTHON:-python3}" -m venv --system-site-packages "$venv" || return 1
    else
      "${SEA_PYTHON:-python3}" -m venv "$venv" || return 1
    fi
    "$venv/bin/python" -m pip install -q --upgrade pip >/dev/null 2>&1 \
      || echo "[sea] (could not upgrade pip; continuing with the venv's own)"
  fi
  # shellcheck disable=SC1091
  source "$venv/bin/activate" || return 1

  req="$root/requirements.txt"
  stamp="$venv/.sea-requirements.sha256"
  want="$(sha256sum "$req" | cut -d' ' -f1)-${SEA_USE_SYSTEM_ROS:-0}"
  if [[ ! -f "$stamp" || "$(<"$stamp")" != "$want" ]]; then
    if ! _sea_env_requirements_met "$req"; then
      echo "[sea] installing pinned requirements"
      if [[ "${SEA_USE_SYSTEM_ROS:-0}" == 1 ]]; then
        grep -v '^ros-' "$req" | python -m pip install -q -r /dev/stdin
      else
        python -m pip install -q -r "$req"
      fi || { echo "[sea] installing the requirements failed" >&2; return 1; }
    fi
    echo "$want" > "$stamp"
  fi

  # DDS isolation defaults: never talk to other machines' graphs by accident.
  export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
  export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
  # The bench's Fast DDS defaults (config/fastdds_profile.xml: reliable writers repair
  # a lost sample within 0.5 s, not 3 s; participants announce every 0.25 s); a profile of the user's own wins.
  export FASTRTPS_DEFAULT_PROFILES_FILE="${FASTRTPS_DEFAULT_PROFILES_FILE:-$root/config/fastdds_profile.xml}"
  # Numba's compiled-kernel cache lives in the build tree, shared by all runs.
  export NUMBA_CACHE_DIR="${NUMBA_CACHE_DIR:-$root/build/.numba_cache}"

  if [[ "${SEA_SKIP_BUILD:-0}" != 1 ]]; then
    stamp="$root/build/.sea-sources.sha256"
    want="$(_sea_env_sources_hash "$root")"
    if [[ "${SEA_FORCE_BUILD:-0}" == 1 || ! -f "$root/install/setup.bash" || ! -f "$stamp" \
          || "$(<"$stamp")" != "$want" ]]; then
      echo "[sea] colcon build"
      mkdir -p "$root/log"
      log="$root/log/sea-colcon-build.txt"
      if ! (cd "$root" && colcon build --symlink-install \
              --event-handlers console_cohesion+ summary+ >"$log" 2>&1); then
        cat "$log" >&2
        echo "[sea] colcon build failed (output above, also in $log)" >&2
        return 1
      fi
      mkdir -p "$root/build" && echo "$want" > "$stamp"
    fi
  fi
  if [[ ! -f "$root/install/setup.bash" ]]; then
    echo "[sea] $root/install/setup.bash is missing: build first (unset SEA_SKIP_BUILD)" >&2
    return 1
  fi
  # shellcheck disable=SC1091
  source "$root/install/setup.bash"
}

# Run with the options this script needs, then give the caller back its own.  The
# options are read in this shell, not through $(set +o): a command substitution does
# not inherit set -e.
_sea_env_caller_options=""
for _sea_env_option in $(compgen -A setopt); do
  case "$_sea_env_option" in emacs | vi | history | monitor) continue ;; esac
  if shopt -qo "$_sea_env_option"; then
    _sea_env_caller_options+="set -o $_sea_env_option;"
  else
    _sea_env_caller_options+="set +o $_sea_env_option;"
  fi
done
unset _sea_env_option
set +e +u +o pipefail
_sea_env_main
_sea_env_status=$?
eval "$_sea_env_caller_options"
unset -f _sea_env_main _sea_env_requirements_met _sea_env_sources_hash
unset _sea_env_caller_options
eval "unset _sea_env_status; return $_sea_env_status"
