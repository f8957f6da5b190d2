"""The same data and the same table on another CPU path (docs/regression.md, "Tolerance").

A subprocess runs with numpy's AVX-512 kernels switched off, numba compiling for a generic
x86-64 and OpenBLAS on its Haswell kernels, and its own cache folder (a cached dataset or
compiled function of this process must not stand in for its own). On an AVX-512 machine this
is the AVX2 machine's arithmetic; on a machine without AVX-512 both runs take the same path
and the test only proves that the emulation changes nothing.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from pathlib import Path

import pytest

from agcctl.config import CONFIG_DIR, load_config
from agcctl.data.synthetic import default_dataset
from agcctl.perftable.regress import DEFAULT_RTOL
from agcctl.training.train import data_fingerprint

OTHER_CPU = {"NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",
             "NUMBA_CPU_NAME": "generic", "OPENBLAS_CORETYPE": "Haswell"}

SIZE = "size-200mw-15min"

DATASET_SCRIPT = """
import hashlib
from agcctl.config import CONFIG_DIR, load_config
from agcctl.data.synthetic import default_dataset
from agcctl.perftable.regress import DEFAULT_RTOL
from agcctl.training.train import data_fingerprint
w = default_dataset(n_days=2, cache=False)["ace_mw"].to_numpy()
print(hashlib.sha256(w.tobytes()).hexdigest(), data_fingerprint(w))
"""


def _env(cache: Path, other_cpu: bool) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in OTHER_CPU}
    env["AGCCTL_CACHE"] = str(cache)
    return {**env, **OTHER_CPU} if other_cpu else env


def _agcctl(args: list[str], env: dict[str, str]) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "agcctl.cli", *args], env=env,
                          capture_output=True, text=True, timeout=900)


def test_default_dataset_has_the_same_bits_on_the_other_cpu_path(tmp_path):
    w = default_dataset(n_days=2, cache=False)["ace_mw"].to_numpy()
    done = subprocess.run([sys.executable, "-c", DATASET_SCRIPT], capture_output=True,
                          text=True, env=_env(tmp_path, True), timeout=300, check=True)
    raw, fingerprint = done.stdout.split()
    assert fingerprint == data_fingerprint(w)
    assert raw == hashlib.sha256(w.tobytes()).hexdigest()

DESIGN_SCRIPT = """
from agcctl.config import SIZE_NAMES, load_config
from agcctl.lqr_design import DESIGN_METHODS, design_gain
for name in SIZE_NAMES:
    for method in DESIGN_METHODS:
        print(name, method, design_gain(load_config(name), method).tobytes().hex())
"""


def test_lqr_designs_have_the_same_bits_on_the_other_cpu_path(tmp_path):
    # LAPACK's Riccati solution differs in its last bits between OpenBLAS's kernels; the
    # rounded design (GAIN_DIGITS) must not
    runs = [subprocess.run([sys.executable, "-c", DESIGN_SCRIPT], capture_output=True,
                           text=True, env=_env(tmp_path, other), timeout=300, check=True).stdout
            for other in (False, True)]
    assert runs[0].count("\n") == 6 * 4 and runs[0] == runs[1]


@pytest.fixture(scope="module")
def native_baseline(tmp_path_factory) -> Path:
    """The quick-profile regression document of one size, computed natively."""
    folder = tmp_path_factory.mktemp("native")
    baseline = folder / "native.json"
    done = _agcctl(["regress", "--profile", "quick", "--sizes", SIZE, "--no-progress",
                    "--update-baseline", "--baseline", str(baseline)], _env(folder, False))
    assert done.returncode == 0, done.stderr
    return baseline


@pytest.mark.slow
def test_quick_table_regression_passes_on_the_other_cpu_path(native_baseline, tmp_path):
    other = _agcctl(["regress", "--profile", "quick", "--sizes", SIZE, "--no-progress",
                     "--baseline", str(native_baseline), "--rtol", "0"], _env(tmp_path, True))
    assert other.returncode == 0, other.stdout + other.stderr
    assert "no drift" in other.stdout


@pytest.mark.slow
def test_default_tolerance_catches_a_one_percent_deadband_change(native_baseline, tmp_path):
    """The tolerance is far above the last-bit spread and far below a real model change."""
    config = tmp_path / f"{SIZE}.toml"
    default = load_config(SIZE).generator.deadband_fraction
    config.write_text((CONFIG_DIR / f"{SIZE}.toml").read_text()
                      + f"[generator]\ndeadband_fraction = {default * 1.01!r}\n")
    done = _agcctl(["regress", "--profile", "quick", "--sizes", str(config), "--no-progress",
                    "--baseline", str(native_baseline)], _env(tmp_path, False))
    assert done.returncode == 1, done.stdout + done.stderr
    assert f"rows[{SIZE}].metrics.proposed.ace2_mean" in done.stdout
    assert f"rtol {DEFAULT_RTOL:g}" in done.stdout
