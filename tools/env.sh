# Source this file (bash) to get the workspace environment: the venv as a ROS 2 Jazzy
# underlay, the colcon install space on top, and the runtime defaults of the project.
# Safe to source more than once; does not require `set +u` from the caller.
_scoop_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export SCOOP_ROOT="$_scoop_root"
export VIRTUAL_ENV="$_scoop_root/.venv"
case ":$PATH:" in *":$VIRTUAL_ENV/bin:"*) ;; *) export PATH="$VIRTUAL_ENV/bin:$PATH" ;; esac
_scoop_site="$VIRTUAL_ENV/lib/python3.11/site-packages"
_scoop_ld="$VIRTUAL_ENV/lib"
for _d in "$_scoop_site"/ros_*.libs; do [ -d "$_d" ] && _scoop_ld="$_scoop_ld:$_d"; done
case ":${LD_LIBRARY_PATH:-}:" in *":$VIRTUAL_ENV/lib:"*) ;; *) export LD_LIBRARY_PATH="$_scoop_ld${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}" ;; esac
# The wheels' .pth bootstrapper re-executes every Python with LD_LIBRARY_PATH; it is set above.
export _ROS_WHEELS_BOOTSTRAP_COMPLETE=1
export AMENT_PREFIX_PATH="${AMENT_PREFIX_PATH:-$VIRTUAL_ENV}"
export CMAKE_PREFIX_PATH="${CMAKE_PREFIX_PATH:-$VIRTUAL_ENV}"
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
# Loopback-only UDP discovery and traffic, no shared memory (a killed process then leaks
# nothing in /dev/shm); see scoop_bringup/config/fastdds_loopback.xml for why not LOCALHOST.
if [ -z "${FASTRTPS_DEFAULT_PROFILES_FILE:-}" ] && [ "${ROS_AUTOMATIC_DISCOVERY_RANGE:-SUBNET}" = SUBNET ]; then
  export FASTRTPS_DEFAULT_PROFILES_FILE="$_scoop_root/scoop_bringup/config/fastdds_loopback.xml"
  export ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET
fi
# The numeric profile under which simulated outcomes and trained models are bit-identical on
# every x86-64 host with AVX2 (scoop_sim/scoop_sim/numeric_profile.py, REFERENCE_ENV; a value
# already set, even empty, is kept): numpy's loops capped at X86_V3, OpenBLAS's Haswell
# kernels, torch's oneDNN capped at AVX2.
export NPY_DISABLE_CPU_FEATURES="${NPY_DISABLE_CPU_FEATURES-X86_V4 AVX512_ICL AVX512_SPR}"
export OPENBLAS_CORETYPE="${OPENBLAS_CORETYPE-Haswell}"
export ONEDNN_MAX_CPU_ISA="${ONEDNN_MAX_CPU_ISA-AVX2}"
export MUJOCO_GL="${MUJOCO_GL:-egl}"
export PYOPENGL_PLATFORM="${PYOPENGL_PLATFORM:-egl}"
if [ -f "$_scoop_root/install/setup.bash" ]; then
  _scoop_u=$(set -o | awk '$1=="nounset"{print $2}')
  set +u
  # shellcheck disable=SC1091
  source "$_scoop_root/install/setup.bash"
  [ "$_scoop_u" = on ] && set -u
fi
# The packages' executables (what `ros2 run PKG EXE` would start) on PATH here.
for _d in "$_scoop_root"/install/*/lib/scoop_*; do
  case ":$PATH:" in *":$_d:"*) ;; *) [ -d "$_d" ] && export PATH="$_d:$PATH" ;; esac
done
unset _scoop_root _scoop_site _scoop_ld _d _scoop_u
