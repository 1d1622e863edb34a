#!/bin/sh
# Assemble the root filesystem of a runtime image (deploy/Dockerfile's builder stage runs this):
#
#   rootfs.sh ROOT BINARY [FILE...]
#
# ROOT gets BINARY in /usr/local/bin, every shared library `ldd BINARY` resolves (at the path where the
# dynamic loader finds it, so no ld.so.cache is needed), the loader itself, each FILE at its own path
# (e.g. a font), /etc/passwd and /etc/group with the unprivileged user dsas (uid/gid 10001), its home
# /var/lib/dsas (the store volume) and /out (simulator output), both owned by it, and /tmp.
# Binaries are stripped of debug info when `strip` exists (the rust image has it; the local base not).
# Fails on a library that ldd cannot find, so an image never ships with a missing one.
set -eu

if [ $# -lt 2 ]; then
  echo "usage: rootfs.sh ROOT BINARY [FILE...]" >&2
  exit 2
fi
root=$1
bin=$2
shift 2
uid=10001

[ -x "$bin" ] || { echo "rootfs.sh: $bin is not an executable file" >&2; exit 1; }

mkdir -p "$root/usr/local/bin" "$root/etc" "$root/var/lib/dsas" "$root/out" "$root/tmp"
dest="$root/usr/local/bin/$(basename "$bin")"
cp "$bin" "$dest"
if command -v strip >/dev/null 2>&1; then
  strip --strip-debug "$dest"
fi

# Lines of ldd: "libx.so.1 => /lib/.../libx.so.1 (0x...)", "/lib64/ld-linux-x86-64.so.2 (0x...)",
# "linux-vdso.so.1 (0x...)" (in the kernel: nothing to copy), or "libx.so.1 => not found".
libs=$(ldd "$bin")
echo "$libs" | while read -r line; do
  case $line in
    *"not found"*)
      echo "rootfs.sh: $bin: $line" >&2
      exit 1
      ;;
    *"=> /"*)
      path=${line#*=> }
      ;;
    /*)
      path=$line
      ;;
    *)
      continue
      ;;
  esac
  path=${path%% (*}
  mkdir -p "$root$(dirname "$path")"
  # -L: the library itself, not Debian's alternatives symlink chain.
  cp -L "$path" "$root$path"
done

for f in "$@"; do
  [ -f "$f" ] || { echo "rootfs.sh: $f: no such file" >&2; exit 1; }
  mkdir -p "$root$(dirname "$f")"
  cp -L "$f" "$root$f"
done

cat >"$root/etc/passwd" <<EOF
root:x:0:0:root:/root:/sbin/nologin
dsas:x:$uid:$uid:dsas:/var/lib/dsas:/sbin/nologin
EOF
cat >"$root/etc/group" <<EOF
root:x:0:
dsas:x:$uid:
EOF
# glibc resolves host names (e.g. the compose service "server") with its built-in files and dns modules.
echo "hosts: files dns" >"$root/etc/nsswitch.conf"

chown "$uid:$uid" "$root/var/lib/dsas" "$root/out"
chmod 0755 "$root/var/lib/dsas" "$root/out"
chmod 1777 "$root/tmp"
echo "rootfs.sh: $root: $(basename "$bin") and $(echo "$libs" | grep -c '/') libraries"
