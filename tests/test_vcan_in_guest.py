"""Run the real-SocketCAN tests (marker ``vcan``, files :data:`GUEST_FILES`) on a real vcan0.

This host's kernel may have no CAN support. Then this test boots a throw-away QEMU guest
with a stock distribution kernel (``.ci/vcan-guest``, see docs/vcan-qemu.md), creates
vcan0 there and runs those tests inside it. Where vcan0 exists natively, the vcan tests
run in this very pytest process instead and this test says so.
"""

import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import vcan_present

ROOT = Path(__file__).resolve().parents[1]
GUEST = ROOT / ".ci" / "vcan-guest"
GUEST_TIMEOUT_S = 1500
GUEST_FILES = ("test_vcan_*.py", "test_faults_replay*.py")
"""Test files whose ``vcan``-marked tests run in the guest."""


def test_vcan_tests_pass_on_a_real_vcan0():
    if vcan_present():
        pytest.skip("vcan0 exists on this host: the vcan tests run natively in this session")
    files = sorted(str(p.relative_to(ROOT)) for pattern in GUEST_FILES
                   for p in (ROOT / "tests").glob(pattern))
    assert files, "no tests/test_vcan_*.py files found"
    cmd = [str(GUEST), "--timeout", str(GUEST_TIMEOUT_S), "--", sys.executable, "-m",
           "pytest", "-m", "vcan", "-q", "-p", "no:cacheprovider", *files]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True,
                          timeout=GUEST_TIMEOUT_S + 120)
    output = proc.stdout + proc.stderr
    assert proc.returncode == 0, f"vcan tests failed in the QEMU guest:\n{output[-6000:]}"
    assert " passed" in output and " failed" not in output, output[-3000:]


def test_the_guest_compiles_into_a_cache_no_host_process_reads(tmp_path):
    if vcan_present():
        pytest.skip("vcan0 exists on this host: no QEMU guest is booted")
    guest_cache = tmp_path / "guest-cache"
    host_cache = tmp_path / "host-cache"
    probe = ("import os, agcctl, numba.core.config as c; "
             "print(os.environ['AGCCTL_CACHE'], os.environ.get('NUMBA_CACHE_DIR'), c.CACHE_DIR)")
    env = {**os.environ, "VCAN_GUEST_CACHE": str(guest_cache), "AGCCTL_CACHE": str(host_cache),
           "NUMBA_CACHE_DIR": str(host_cache / "numba")}
    # the kernel and initramfs of the usual cache (fetched there once), linked into this one
    default = Path(os.environ.get("VCAN_GUEST_CACHE") or Path(
        os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "agcctl-vcan-guest")
    subprocess.run([str(GUEST), "--prepare"], check=True, capture_output=True, timeout=900)
    guest_cache.mkdir()
    for item in default.glob("*"):
        (guest_cache / item.name).symlink_to(item)
    proc = subprocess.run([str(GUEST), "--quiet", "--timeout", "300", "--", sys.executable,
                           "-c", probe], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=420)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    agcctl_cache, numba_env, numba_dir = proc.stdout.split()[-3:]
    assert agcctl_cache == str(guest_cache / "agcctl")
    assert numba_env == "None"
    assert Path(numba_dir).parent == guest_cache / "agcctl"
