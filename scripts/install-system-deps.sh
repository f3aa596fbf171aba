#!/usr/bin/env bash
# Headless rendering needs EGL (Mesa's software renderer on a CPU-only machine)
# and ffmpeg-free video writing needs nothing more. Installs only what is missing.
set -euo pipefail
need=()
ldconfig -p | grep -q 'libEGL.so.1' || need+=(libegl1)
ldconfig -p | grep -q 'libEGL_mesa' || need+=(libegl-mesa0 libgl1-mesa-dri)
ldconfig -p | grep -q 'libGL.so.1' || need+=(libgl1)
ldconfig -p | grep -q 'libOpenGL.so.0' || need+=(libopengl0)
ldconfig -p | grep -q 'libgomp.so.1' || need+=(libgomp1)
ldconfig -p | grep -q 'libusb-1.0.so.0' || need+=(libusb-1.0-0)  # open3d (extra icp)
if [ ${#need[@]} -eq 0 ]; then exit 0; fi
if [ "$(id -u)" -ne 0 ]; then
  echo "afford: missing system libraries: ${need[*]}; install them with: sudo apt-get install ${need[*]}" >&2
  exit 1
fi
echo "afford: installing system libraries: ${need[*]}"
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null
