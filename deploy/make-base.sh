#!/usr/bin/env bash
# Make the builder base image that deploy/Dockerfile uses where no registry can be reached: a minimal
# Debian bookworm (its Essential set: sh, coreutils, ldd) with the shared libraries the dsas binaries link
# (Debian's OpenBLAS, libgfortran5) and the plot font, made with mmdebstrap and loaded with `docker import`.
#
#   deploy/make-base.sh [IMAGE]      # default dsas-base:bookworm; FORCE=1 remakes an existing image
#
# Idempotent: an existing IMAGE is kept. Measured here (2 cores, deb.debian.org): about 27 s with the
# chroot on tmpfs (/dev/shm), about 60 s on the disk; see deploy/README.md.
set -euo pipefail

IMAGE=${1:-dsas-base:bookworm}
SUITE=bookworm
MIRROR=${DSAS_DEBIAN_MIRROR:-http://deb.debian.org/debian}
# What the builder stage of deploy/Dockerfile needs beyond the Essential set: the runtime libraries of
# the binaries (ldd finds them there and deploy/rootfs.sh copies them), the client's plot font, and
# binutils: rootfs.sh strips the debug info of host-built binaries (dsas-server: 80 MB -> 16 MB in dev).
PACKAGES=libopenblas0-pthread,fonts-dejavu-core,binutils

if docker image inspect "$IMAGE" >/dev/null 2>&1 && [ -z "${FORCE:-}" ]; then
  echo "make-base: $IMAGE exists (FORCE=1 remakes it)"
  exit 0
fi

if ! command -v mmdebstrap >/dev/null 2>&1; then
  sudo=""; [ "$(id -u)" = 0 ] || sudo=sudo
  echo "make-base: installing mmdebstrap"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq mmdebstrap >/dev/null
fi

# dpkg's fsyncs dominate on a virtual disk: build on tmpfs when there is one.
parent=/tmp
if [ -d /dev/shm ] && [ -w /dev/shm ]; then parent=/dev/shm; fi
work=$(mktemp -d "$parent/dsas-base.XXXXXX")
trap 'rm -rf "$work"' EXIT

start=$(date +%s)
TMPDIR=$work mmdebstrap --quiet --variant=essential --include="$PACKAGES" \
  --dpkgopt=force-unsafe-io \
  --dpkgopt='path-exclude=/usr/share/doc/*' --dpkgopt='path-exclude=/usr/share/man/*' \
  --dpkgopt='path-exclude=/usr/share/locale/*' --dpkgopt='path-exclude=/usr/share/info/*' \
  "$SUITE" "$work/rootfs.tar" "$MIRROR"
# The tarball is complete before anything is imported: a failed bootstrap never leaves an image behind.
docker import --change 'CMD ["/bin/sh"]' \
  --message "dsas builder base: mmdebstrap $SUITE essential + $PACKAGES" \
  "$work/rootfs.tar" "$IMAGE" >/dev/null
echo "make-base: $IMAGE made in $(( $(date +%s) - start )) s"
