#!/usr/bin/env bash
# Make the builder base image that deploy/Dockerfile uses where no registry can be reached: a minimal
# Debian bookworm (its Essential set: sh, coreutils, ldd) with the shared libraries the dsas binaries link
# (Debian's OpenBLAS, libgfortran5), the plot font and HAProxy, made with mmdebstrap and loaded with
# `docker import`.
#
#   deploy/make-base.sh [IMAGE]      # default dsas-base:bookworm; FORCE=1 remakes an existing image
#
# Cached by tag: an existing IMAGE made by this very script (its label org.dsas.base.recipe is the hash of
# this file) is kept; one made by another version of the script is remade, and the old image removed.
# Measured here (2 cores, deb.debian.org, chroot on tmpfs): about 20 s, `docker import` included; see
# deploy/README.md.
set -euo pipefail

IMAGE=${1:-dsas-base:bookworm}
SUITE=bookworm
MIRROR=${DSAS_DEBIAN_MIRROR:-http://deb.debian.org/debian}
# Security updates too: the proxy image faces every client, and the host's own packages (whose glibc the
# host-built binaries link) come from there as well.
SECURITY_MIRROR=${DSAS_DEBIAN_SECURITY_MIRROR:-http://deb.debian.org/debian-security}
# What the builder stage of deploy/Dockerfile needs beyond the Essential set: the runtime libraries of
# the binaries (ldd finds them there and deploy/rootfs.sh copies them), the client's plot font, and
# binutils: rootfs.sh strips the debug info of host-built binaries (dsas-server: 80 MB -> 16 MB in dev);
# haproxy: the proxy image's binary and libraries (Debian's build, not compiled here).
PACKAGES=libopenblas0-pthread,fonts-dejavu-core,binutils,haproxy
RECIPE=$(sha256sum "$0" | cut -c1-16)

old=$(docker image inspect -f '{{.Id}} {{with .Config.Labels}}{{index . "org.dsas.base.recipe"}}{{end}}' "$IMAGE" \
  2>/dev/null || true)
if [ -n "$old" ] && [ -z "${FORCE:-}" ]; then
  if [ "${old#* }" = "$RECIPE" ]; then
    echo "make-base: $IMAGE exists (recipe $RECIPE; FORCE=1 remakes it)"
    exit 0
  fi
  echo "make-base: $IMAGE was made by another version of make-base.sh (recipe '${old#* }'): remaking it"
fi

sudo=""; [ "$(id -u)" = 0 ] || sudo=sudo
if ! command -v mmdebstrap >/dev/null 2>&1; then
  echo "make-base: installing mmdebstrap"
  # The package lists are usually fresh (make deps updated them); update only when the install fails.
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq mmdebstrap >/dev/null 2>&1 || {
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq mmdebstrap >/dev/null
  }
fi

# dpkg's fsyncs dominate on a virtual disk: build on tmpfs when there is one.
parent=/tmp
if [ -d /dev/shm ] && [ -w /dev/shm ]; then parent=/dev/shm; fi
work=$(mktemp -d "$parent/dsas-base.XXXXXX")
trap 'rm -rf "$work"' EXIT

# Merged /usr by the hook (symlinks and usr-is-merged) rather than by the usrmerge package, which would
# pull in perl. Documentation is deleted at the end rather than excluded by dpkg path-exclude options:
# with those, mmdebstrap filters every essential package through a Python tar filter (38 s instead of 18).
hooks=()
if [ -d /usr/share/mmdebstrap/hooks/merged-usr ]; then
  hooks=(--hook-dir=/usr/share/mmdebstrap/hooks/merged-usr)
fi
start=$(date +%s)
# Its output (the hooks' dpkg runs are not quiet) only when it fails.
TMPDIR=$work mmdebstrap --quiet --variant=essential --include="$PACKAGES" "${hooks[@]}" \
  --dpkgopt=force-unsafe-io \
  --customize-hook='rm -rf "$1"/usr/share/doc "$1"/usr/share/man "$1"/usr/share/info "$1"/usr/share/locale' \
  "$SUITE" "$work/rootfs.tar" "deb $MIRROR $SUITE main" "deb $SECURITY_MIRROR $SUITE-security main" \
  >"$work/mmdebstrap.log" 2>&1 \
  || { cat "$work/mmdebstrap.log" >&2; echo "make-base: mmdebstrap failed" >&2; exit 1; }
# The tarball is complete before anything is imported: a failed bootstrap never leaves an image behind.
docker import --change 'CMD ["/bin/sh"]' --change "LABEL org.dsas.base.recipe=$RECIPE" \
  --message "dsas builder base: mmdebstrap $SUITE essential + $PACKAGES" \
  "$work/rootfs.tar" "$IMAGE" >/dev/null
# The image this one replaces (now untagged), unless something still uses it.
if [ -n "$old" ] && [ "${old%% *}" != "$(docker image inspect -f '{{.Id}}' "$IMAGE")" ]; then
  docker rmi "${old%% *}" >/dev/null 2>&1 || true
fi
echo "make-base: $IMAGE made in $(( $(date +%s) - start )) s (recipe $RECIPE)"
