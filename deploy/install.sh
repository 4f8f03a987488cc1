#!/usr/bin/env bash
# Install the ellipsemap runtime bundle (this folder, dist/) on the robot:
#   sudo ./install.sh                                   # /opt/ellipsemap + systemd unit
#   sudo ./install.sh --enable                          # ... and start it now and at boot
#   ./install.sh --prefix ~/ellipsemap --no-systemd     # without root: a user install
#   sudo ./install.sh --wheelhouse /media/usb/wheels    # offline: dependencies from a folder
#   sudo ./install.sh --ros2                            # rclpy as pip wheels: no ROS install needed
#
# 1. checks the bundle against MANIFEST.json (sha256 of every file);
# 2. creates a virtual environment <prefix>/venv and installs the wheel with [replay]
#    (numpy, scipy, onnxruntime, rich, pyyaml, rosbags: never torch), with --ros2 (or, sudo drops
#    the caller's, sudo ELLIPSEMAP_ROS2=1 ./install.sh) also [ros2]: rclpy, Fast DDS, the messages;
# 3. copies the models to <prefix>/models, the runtime config to <prefix>/config/runtime (an
#    edited one is kept as config/runtime.bak-<time>), the node wrapper to <prefix>/bin, the
#    launch file and runbook to <prefix>/share/ellipsemap, and checks the copies;
# 4. loads the default model in the new environment (and checks that torch is not imported);
#    with --ros2, initialises rclpy there;
# 5. as root with systemd: /etc/systemd/system/ellipsemap.service and, once, /etc/default/ellipsemap.
# See RUNBOOK.md. Exit status: 0 done, 1 a check failed, 2 a usage error.
set -euo pipefail

HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
PREFIX=/opt/ellipsemap
PYTHON=python3
SITE=auto          # --system-site-packages where ROS 2 is installed (rclpy visible), unless --ros2
ROS2="${ELLIPSEMAP_ROS2:-0}"   # 1: rclpy from the pip wheels (the ros2 extra)
SYSTEMD=auto       # as root, where systemctl exists
ENABLE=0
SERVICE_USER="${SUDO_USER:-$(id -un)}"
PIP_ARGS=()

usage() { sed -n '2,19p' "$0" | sed 's/^# \{0,1\}//'; cat <<'EOF'
Options:
  --prefix DIR                 where to install (default /opt/ellipsemap)
  --python PY                  the interpreter of the venv (default python3; 3.10 or newer)
  --ros2                       rclpy from pip wheels (x86_64 Linux; or sudo ELLIPSEMAP_ROS2=1 ./install.sh): no ROS install
  --system-site-packages       let the venv see system packages (default where /opt/ros exists and no --ros2)
  --no-system-site-packages    an isolated venv (no ROS install visible: the node needs --ros2)
  --user NAME                  the user the service runs as (default: $SUDO_USER, else you)
  --no-systemd                 install no unit and no /etc/default/ellipsemap
  --enable                     systemctl enable --now ellipsemap after installing
  --wheelhouse DIR             install the dependencies from DIR only (pip --no-index --find-links DIR)
  --pip-arg ARG                pass ARG to pip install (repeatable)
EOF
}

while [[ $# -gt 0 ]]; do
  case "$1" in
    --prefix) PREFIX="$2"; shift 2 ;;
    --python) PYTHON="$2"; shift 2 ;;
    --ros2) ROS2=1; shift ;;
    --system-site-packages) SITE=yes; shift ;;
    --no-system-site-packages) SITE=no; shift ;;
    --user) SERVICE_USER="$2"; shift 2 ;;
    --no-systemd) SYSTEMD=no; shift ;;
    --enable) ENABLE=1; SYSTEMD=yes; shift ;;
    --wheelhouse) PIP_ARGS+=(--no-index --find-links "$2"); shift 2 ;;
    --pip-arg) PIP_ARGS+=("$2"); shift 2 ;;
    -h|--help) usage; exit 0 ;;
    *) echo "install.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
  esac
done

say() { echo "install.sh: $*"; }
die() { echo "install.sh: error: $*" >&2; exit 1; }

command -v "$PYTHON" >/dev/null || die "no $PYTHON (pass --python)"
"$PYTHON" -c 'import sys; sys.exit(sys.version_info < (3, 10))' || die "$PYTHON is older than 3.10"
"$PYTHON" -c 'import venv, ensurepip' 2>/dev/null || die "$PYTHON cannot create a venv (apt install python3-venv)"
mkdir -p "$PREFIX"
PREFIX="$(cd "$PREFIX" && pwd)"

# --- 1. the bundle -------------------------------------------------------------------------------
[[ -f "$HERE/MANIFEST.json" ]] || die "no MANIFEST.json beside install.sh: run it from the bundle (dist/)"
"$PYTHON" "$HERE/deploy/verify_manifest.py" "$HERE" || die "the bundle in $HERE does not match its manifest (copy it again)"
read -r WHEEL VERSION DEFAULT_MODEL EXTRAS < <("$PYTHON" -c 'import json, sys
m = json.load(open(sys.argv[1]))
print(m["wheel"], m["version"], m["default_model"], ",".join(m["install_extras"]))' "$HERE/MANIFEST.json")
if [[ "$ROS2" == 1 ]]; then EXTRAS="$EXTRAS,ros2"; fi
say "ellipsemap $VERSION ($WHEEL) from $HERE into $PREFIX"

# a running service is stopped for the upgrade and started again at the end
WAS_ACTIVE=0
if [[ "$SYSTEMD" != no && "$(id -u)" == 0 ]] && command -v systemctl >/dev/null \
   && systemctl is-active --quiet ellipsemap 2>/dev/null; then
  say "stopping the running ellipsemap service for the upgrade"
  systemctl stop ellipsemap
  WAS_ACTIVE=1
fi

# --- 2. the virtual environment ------------------------------------------------------------------
if [[ "$SITE" == auto ]]; then
  # the wheels' rclpy in an isolated venv: one rclpy, not the wheels' beside a ROS install's
  if [[ -d /opt/ros && "$ROS2" != 1 ]]; then SITE=yes; else SITE=no; fi
fi
VENV_ARGS=(--clear)
if [[ "$SITE" == yes ]]; then VENV_ARGS+=(--system-site-packages); fi
say "creating $PREFIX/venv (${VENV_ARGS[*]})"
"$PYTHON" -m venv "${VENV_ARGS[@]}" "$PREFIX/venv"
VPY="$PREFIX/venv/bin/python"
say "installing $WHEEL[$EXTRAS] and its dependencies"
"$VPY" -m pip install --quiet --disable-pip-version-check ${PIP_ARGS[@]+"${PIP_ARGS[@]}"} "$HERE/$WHEEL[$EXTRAS]" \
  || die "pip could not install $WHEEL[$EXTRAS] (offline? use --wheelhouse DIR)"
if [[ "$ROS2" == 1 ]]; then
  # rclpy.init writes a log; a throwaway folder for it, gone however the script ends
  ROS_CHECK_LOG="$(mktemp -d)"
  trap 'rm -rf "$ROS_CHECK_LOG"' EXIT
  ROS_LOG_DIR="$ROS_CHECK_LOG" "$VPY" -c 'import rclpy, sensor_msgs.msg, geometry_msgs.msg, nav_msgs.msg, visualization_msgs.msg
rclpy.init(args=[]); rclpy.shutdown()' \
    || die "rclpy from the ros2 wheels does not load (the wheels are for x86_64 Linux, glibc 2.28+; elsewhere install ROS 2 and run without --ros2)"
  say "rclpy ok (pip wheels, no ROS install needed)"
fi

# --- 3. models, config, scripts ------------------------------------------------------------------
replace_dir() {   # replace_dir SRC DST: DST becomes a copy of SRC (built beside it, then renamed)
  rm -rf "$2.new"; cp -R "$1" "$2.new"; rm -rf "$2"; mv "$2.new" "$2"
}
replace_dir "$HERE/models" "$PREFIX/models"
mkdir -p "$PREFIX/config"
if [[ -d "$PREFIX/config/runtime" ]] && ! diff -rq "$HERE/config/runtime" "$PREFIX/config/runtime" >/dev/null 2>&1; then
  BACKUP="$PREFIX/config/runtime.bak-$(date +%Y%m%d-%H%M%S)"
  cp -R "$PREFIX/config/runtime" "$BACKUP"
  say "notice: $PREFIX/config/runtime differed from the bundle's; the old one is kept in $BACKUP"
fi
replace_dir "$HERE/config/runtime" "$PREFIX/config/runtime"
mkdir -p "$PREFIX/bin" "$PREFIX/share/ellipsemap"
sed -e "s|@PREFIX@|$PREFIX|g" -e "s|@MODEL@|$PREFIX/$DEFAULT_MODEL|g" "$HERE/deploy/ellipsemap-node.sh" \
  > "$PREFIX/bin/ellipsemap-node"
chmod 755 "$PREFIX/bin/ellipsemap-node"
# `ellipsemap` with the installed runtime config as its default (ELLIPSEMAP_CONF=<prefix>/config)
printf '#!/bin/sh\n: "${ELLIPSEMAP_CONF:=%s/config}"\nexport ELLIPSEMAP_CONF\nexec "%s/venv/bin/ellipsemap" "$@"\n' \
  "$PREFIX" "$PREFIX" > "$PREFIX/bin/ellipsemap"
chmod 755 "$PREFIX/bin/ellipsemap"
for f in ellipsemap.launch.py verify_manifest.py; do cp "$HERE/deploy/$f" "$PREFIX/share/ellipsemap/$f"; done
cp "$HERE/RUNBOOK.md" "$PREFIX/share/ellipsemap/RUNBOOK.md"
sed -e "s|@PREFIX@|$PREFIX|g" -e "s|@MODEL@|$PREFIX/$DEFAULT_MODEL|g" "$HERE/deploy/ellipsemap.env" \
  > "$PREFIX/share/ellipsemap/ellipsemap.env"
cp "$HERE/MANIFEST.json" "$PREFIX/MANIFEST.json"
"$PYTHON" "$HERE/deploy/verify_manifest.py" "$PREFIX" --only models/ config/ \
  || die "the installed models or config in $PREFIX do not match the manifest"

# --- 4. the runtime loads its model, without torch -----------------------------------------------
"$VPY" - "$PREFIX/$DEFAULT_MODEL" "$PREFIX/config/runtime" <<'EOF' || die "the installed runtime cannot run its model"
import sys
import numpy as np
from ellipsemap import __version__
from ellipsemap.runtime import SituationAwareness
sa = SituationAwareness.from_model(sys.argv[1], config_dir=sys.argv[2])
z = sa.detector.detect(np.full((2, sa.geometry.n_beams), 4.0))
assert z.shape == (2, 5) and np.isfinite(z).all(), z
assert "torch" not in sys.modules, "the runtime imported torch"
import onnxruntime
print(f"install.sh: runtime ok: ellipsemap {__version__}, onnxruntime {onnxruntime.__version__}, "
      f"model {sys.argv[1]} ({sa.geometry.describe()})")
EOF

# --- 5. systemd ----------------------------------------------------------------------------------
if [[ "$SYSTEMD" == auto ]]; then
  if [[ "$(id -u)" == 0 ]] && command -v systemctl >/dev/null; then SYSTEMD=yes; else SYSTEMD=no; fi
fi
if [[ "$SYSTEMD" == yes ]]; then
  [[ "$(id -u)" == 0 ]] || die "the systemd unit needs root (sudo), or pass --no-systemd"
  command -v systemctl >/dev/null || die "no systemctl here; pass --no-systemd"
  id "$SERVICE_USER" >/dev/null 2>&1 || die "no user $SERVICE_USER for the service (--user NAME)"
  sed -e "s|@PREFIX@|$PREFIX|g" -e "s|@USER@|$SERVICE_USER|g" "$HERE/deploy/ellipsemap.service" \
    > /etc/systemd/system/ellipsemap.service
  if [[ -f /etc/default/ellipsemap ]]; then
    say "kept /etc/default/ellipsemap (new defaults: $PREFIX/share/ellipsemap/ellipsemap.env)"
  else
    cp "$PREFIX/share/ellipsemap/ellipsemap.env" /etc/default/ellipsemap
    say "wrote /etc/default/ellipsemap: set the scan and pose topics there"
  fi
  systemctl daemon-reload
  if [[ "$ENABLE" == 1 ]]; then
    systemctl enable --now ellipsemap
    say "ellipsemap enabled and started (journalctl -u ellipsemap -f)"
  elif [[ "$WAS_ACTIVE" == 1 ]]; then
    systemctl start ellipsemap
    say "ellipsemap started again"
  else
    say "unit installed: sudo systemctl enable --now ellipsemap"
  fi
else
  say "no systemd unit installed (start the node with $PREFIX/bin/ellipsemap-node)"
fi
say "done: $PREFIX (check a recording: $PREFIX/bin/ellipsemap replay FILE --model $PREFIX/$DEFAULT_MODEL)"
