#!/usr/bin/env bash
# Checks that the README's test command passes on a bare Debian 12 machine: a debootstrap
# minbase root (cached as a tarball, so the check repeats from the same bare state), a clone
# of this repository's HEAD in it, and `bash .ci/run` under chroot with the network of the host.
# Run as root:  deploy/check-bare-root.sh [--cache DIR] [--keep]
#   --cache DIR  where the minbase tarball lives (default /var/cache/pelletdem-bare)
#   --keep       leave the root (DIR/root) for a look afterwards
# Prints run-tests.sh's own step times (install, configure, build, tests); exit status is .ci/run's.
set -euo pipefail
cache=/var/cache/pelletdem-bare
keep=0
while [ $# -gt 0 ]; do
  case "$1" in
    --cache) cache="$2"; shift 2 ;;
    --keep) keep=1; shift ;;
    *) echo "usage: $0 [--cache DIR] [--keep]" >&2; exit 2 ;;
  esac
done
[ "$(id -u)" = 0 ] || { echo "check-bare-root: must run as root (debootstrap, chroot)" >&2; exit 2; }
command -v debootstrap >/dev/null || { apt-get update -qq && apt-get install -y -qq debootstrap; }
repo="$(cd "$(dirname "$0")/.." && pwd)"
mkdir -p "$cache"
tarball="$cache/bookworm-minbase.tar"
if [ ! -f "$tarball" ]; then
  stage="$cache/stage"
  rm -rf "$stage"
  debootstrap --variant=minbase bookworm "$stage" http://deb.debian.org/debian
  # a Debian 12 machine as installed: the point release's updates and the security archive
  cat > "$stage/etc/apt/sources.list" <<'SRC'
deb http://deb.debian.org/debian bookworm main
deb http://deb.debian.org/debian bookworm-updates main
deb http://deb.debian.org/debian-security bookworm-security main
SRC
  tar -C "$stage" -cf "$tarball.part" . && mv "$tarball.part" "$tarball"
  rm -rf "$stage"
fi
root="$cache/root"
cleanup() {
  for m in dev sys proc; do umount -R "$root/$m" 2>/dev/null || true; done
  [ "$keep" = 1 ] || rm -rf --one-file-system "$root"
}
trap cleanup EXIT
rm -rf --one-file-system "$root"
mkdir -p "$root"
tar -C "$root" -xf "$tarball"
cp /etc/resolv.conf "$root/etc/resolv.conf"
git clone -q "$repo" "$root/work/pelletdem"
mount -t proc proc "$root/proc"
mount --rbind /sys "$root/sys" && mount --make-rslave "$root/sys"
mount --rbind /dev "$root/dev" && mount --make-rslave "$root/dev"
start=$SECONDS
rc=0
chroot "$root" /usr/bin/env -i PATH=/usr/sbin:/usr/bin:/sbin:/bin HOME=/root LANG=C.UTF-8 \
  bash -c 'cd /work/pelletdem && bash .ci/run' || rc=$?
echo "check-bare-root: .ci/run exited $rc after $((SECONDS - start)) s in a bare Debian 12 root"
exit "$rc"
