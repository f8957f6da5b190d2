#!/bin/busybox sh
# /init (PID 1) of the throw-away QEMU guest started by .ci/vcan-guest.
#
# Runs under busybox (static) from the initramfs. It
#   1. loads the virtio/9p and CAN kernel modules listed in /modules.order,
#   2. mounts the job dir (9p tag "job", uncached so output streams live) on /job
#      and the host's root file system (9p tag "hostroot", cache=loose) on /mnt/host,
#   3. creates and raises vcan0 (network devices are per-namespace, not per-root,
#      so the chroot sees it),
#   4. mounts proc, sys, dev, dev/pts, dev/shm and run inside /mnt/host, and /tmp as an
#      overlay (host /tmp readable, writes kept in guest RAM) unless vcantmp=host,
#   5. runs /job/run.sh with the host's /bin/bash inside chroot /mnt/host,
#      output -> /job/output, exit status -> /job/rc,
#   6. syncs and powers off.
# vcanjob=<dir> on the kernel command line is the job dir's host path (for logs).
# Any failure is written to /job/guest-error before powering off, so the host
# side can tell "the command failed" from "the guest failed".

export PATH=/bin:/sbin
/bin/busybox mkdir -p /bin /sbin /proc /sys /dev /mnt/host /tmp
/bin/busybox --install -s /bin

mount -t proc proc /proc
mount -t sysfs sysfs /sys
mount -t devtmpfs devtmpfs /dev
exec </dev/null >/dev/console 2>&1

R=/mnt/host
JOB=
JOBDIR=
TMPMODE=overlay
RWDIR=
NINEP_BASE=trans=virtio,version=9p2000.L,msize=512000
NINEP_OPTS=trans=virtio,version=9p2000.L
# shellcheck disable=SC2013  # word splitting is intended
for arg in $(cat /proc/cmdline); do
    case "$arg" in
        vcanjob=*) JOB=${arg#vcanjob=} ;;
        vcantmp=*) TMPMODE=${arg#vcantmp=} ;;
        vcanrw=*) RWDIR=${arg#vcanrw=} ;;
        vcan9p=*) NINEP_OPTS="$NINEP_OPTS,$(echo "${arg#vcan9p=}" | tr ':' ',')" ;;
    esac
done

log() { echo "vcan-guest-init: $*"; }
uptime_s() { cut -d' ' -f1 /proc/uptime; }
halt_now() { sync; poweroff -f; sleep 5; echo o > /proc/sysrq-trigger; }
fail() {
    log "FATAL: $*"
    if [ -n "$JOBDIR" ] && [ -d "$JOBDIR" ]; then
        echo "$*" > "$JOBDIR/guest-error"
    fi
    halt_now
}

[ -n "$JOB" ] || fail "no vcanjob=<dir> on the kernel command line"

# shellcheck disable=SC2013
for m in $(cat /modules.order); do
    insmod "/lib/modules/$m.ko" || fail "insmod $m failed"
done

mkdir -p /job
mount -t 9p -o "$NINEP_BASE" job /job || fail "mount 9p job dir failed"
JOBDIR=/job
[ -r /job/run.sh ] || fail "job file run.sh not visible over 9p"
mount -t 9p -o "$NINEP_OPTS" hostroot "$R" || fail "mount 9p hostroot ($NINEP_OPTS) failed"

ip link set up dev lo || fail "ip link set up lo failed"
ip link add dev vcan0 type vcan || fail "ip link add vcan0 type vcan failed"
ip link set up dev vcan0 || fail "ip link set up vcan0 failed"

mount -t proc proc "$R/proc" || fail "mount proc in chroot failed"
mount -t sysfs sysfs "$R/sys" || fail "mount sysfs in chroot failed"
mount -t devtmpfs devtmpfs "$R/dev" || fail "mount devtmpfs in chroot failed"
mkdir -p "$R/dev/pts" "$R/dev/shm"
mount -t devpts -o newinstance,ptmxmode=0666,mode=0620 devpts "$R/dev/pts" \
    || fail "mount devpts in chroot failed"
[ -e "$R/dev/ptmx" ] || ln -s pts/ptmx "$R/dev/ptmx"
mount -t tmpfs -o mode=1777 shm "$R/dev/shm" || fail "mount /dev/shm in chroot failed"
# Keep the guest from scribbling over the host's /run (pid files, sockets).
[ -d "$R/run" ] || fail "host root has no /run"
mount -t tmpfs -o mode=0755 run "$R/run" || fail "mount /run in chroot failed"
mkdir -p "$R/run/vcan-guest"
cp /job/run.sh "$R/run/vcan-guest/run.sh" || fail "copying run.sh failed"

# AF_UNIX sockets cannot be bound on 9p (ENXIO), which breaks multiprocessing
# managers, forkserver, asyncio unix servers... Overlay a tmpfs on /tmp: host
# files stay readable, new files (and sockets) live in guest RAM. vcanrw=<dir
# under /tmp> (the caller's cwd) stays the host's, read-write, via a bind mount.
case "$TMPMODE" in
    overlay)
        if [ -n "$RWDIR" ]; then
            mkdir -p /rwdir
            mount --bind "$R$RWDIR" /rwdir || fail "bind-mount of $RWDIR failed"
        fi
        mkdir -p /ovl
        mount -t tmpfs -o mode=0755 ovl /ovl || fail "mount tmpfs for /tmp overlay failed"
        mkdir -p /ovl/upper /ovl/work
        chmod 1777 /ovl/upper
        mount -t overlay -o "lowerdir=$R/tmp,upperdir=/ovl/upper,workdir=/ovl/work" \
            overlay "$R/tmp" || fail "overlay mount on /tmp failed"
        if [ -n "$RWDIR" ]; then
            mount --bind /rwdir "$R$RWDIR" || fail "re-binding $RWDIR over the /tmp overlay failed"
        fi
        ;;
    host) ;;
    *) fail "unknown vcantmp=$TMPMODE" ;;
esac

uptime_s > /job/boot-uptime
log "booted in $(uptime_s)s; running job $JOB (/tmp: $TMPMODE)"
[ -x "$R/bin/bash" ] || fail "host root has no /bin/bash"
chroot "$R" /bin/bash /run/vcan-guest/run.sh > /job/output 2>&1 < /dev/null
rc=$?
uptime_s > /job/end-uptime
echo "$rc" > /job/rc.tmp && mv /job/rc.tmp /job/rc
log "job finished with rc=$rc at $(uptime_s)s"
halt_now
