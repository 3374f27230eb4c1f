# Source this file (`source env.sh`) for a shell in which roslaunch/rostest/rosrun find the
# package, `python` is the project's venv and the `kmdkl-racing` command is on PATH.
# `make build` (or `make test` / `make demo`) creates what it needs.
_kmdkl_root="$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")" && pwd)"
if [ ! -f "$_kmdkl_root/.ws/devel/setup.bash" ] || [ ! -x "$_kmdkl_root/.venv/bin/python" ]; then
    echo "kmdkl_racing is not built yet: run 'make build' in $_kmdkl_root" >&2
    return 1 2>/dev/null || exit 1
fi
source "$_kmdkl_root/.ws/devel/setup.bash"
VIRTUAL_ENV_DISABLE_PROMPT=1 source "$_kmdkl_root/.venv/bin/activate"
export PATH="$_kmdkl_root/bin:$PATH"
export ROS_PYTHON_VERSION=3
export KMDKL_RACING_ROOT="$_kmdkl_root"
unset _kmdkl_root
