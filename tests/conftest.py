from pathlib import Path

import numpy as np
import pytest

from agcctl.config import Config

ARPHRD_CAN = 280


def vcan_present(channel: str = "vcan0") -> bool:
    """True when the kernel has a CAN interface named ``channel`` (e.g. a vcan)."""
    try:
        return int((Path("/sys/class/net") / channel / "type").read_text()) == ARPHRD_CAN
    except (OSError, ValueError):
        return False


_DESELECTED_VCAN: list[str] = []


def pytest_collection_modifyitems(config, items):
    """Without vcan0 here, vcan tests run in the QEMU guest (tests/test_vcan_in_guest.py)."""
    if vcan_present() or config.getoption("-m"):
        return
    keep, drop = [], []
    for item in items:
        (drop if item.get_closest_marker("vcan") else keep).append(item)
    if drop:
        config.hook.pytest_deselected(items=drop)
        items[:] = keep
        _DESELECTED_VCAN.extend(item.nodeid for item in drop)


_REAL_DATA: dict[str, object] = {}
"""Status of the real PJM files, looked up once per session (see :func:`_real_data_status`)."""


def _real_data_status() -> tuple[str, str]:
    """``(state, line)``: state ``run``, ``skip`` or ``required`` (files missing), and its line.

    Imported and looked up on first use only: sessions without ``real_data`` tests (the vcan
    guest) need not import pandas for it.
    """
    if not _REAL_DATA:
        from tests_support import (
            REQUIRE_REAL_DATA_ENV,
            current_pjm_dir,
            missing_real_data_line,
            missing_real_files,
            real_data_required,
        )

        folder = current_pjm_dir()
        missing = missing_real_files(folder)
        if not missing:
            state, line = "run", f"real PJM data: {folder}: real_data tests run"
        elif real_data_required():
            state = "required"
            line = f"{missing_real_data_line(folder, missing)} [{REQUIRE_REAL_DATA_ENV}=1]"
        else:
            state, line = "skip", missing_real_data_line(folder, missing)
        _REAL_DATA.update(state=state, line=line, skipped=0)
    return _REAL_DATA["state"], _REAL_DATA["line"]


def pytest_report_header(config):
    state, line = _real_data_status()
    if state == "run":
        return line
    if state == "skip":
        return f"real_data tests are SKIPPED: {line}"
    return f"real_data tests are REQUIRED and cannot run: {line}"


class _RealDataGate:
    """Plugin (a second ``pytest_collection_modifyitems`` beside the vcan one above)."""

    @pytest.hookimpl(trylast=True)  # after -m/-k deselection: only the tests that will run
    def pytest_collection_modifyitems(self, config, items):
        """Skip the ``real_data`` tests when the real PJM files are missing (fail if required)."""
        marked = [item for item in items if item.get_closest_marker("real_data")]
        if not marked:
            return
        state, line = _real_data_status()
        if state == "required":
            raise pytest.UsageError(line)
        if state == "skip":
            skip = pytest.mark.skip(reason=line)
            for item in marked:
                item.add_marker(skip)
            _REAL_DATA["skipped"] = len(marked)


def pytest_configure(config):
    config.pluginmanager.register(_RealDataGate(), "agcctl-real-data-gate")


_NOTES: dict[str, int] = {}
"""Counts for the summary notes, from this process or, under ``pytest -n``, its workers."""


def pytest_sessionfinish(session):
    """Under pytest-xdist, hand this worker's counts to the controlling process."""
    counts = {"real_data_skipped": _REAL_DATA.get("skipped", 0),
              "vcan_deselected": len(_DESELECTED_VCAN)}
    worker_output = getattr(session.config, "workeroutput", None)
    if worker_output is not None:
        worker_output["agcctl_notes"] = counts
    else:
        for key, value in counts.items():
            _NOTES[key] = max(_NOTES.get(key, 0), value)


@pytest.hookimpl(optionalhook=True)
def pytest_testnodedown(node, error):
    """pytest-xdist: a worker ended; every worker collects all tests, so keep the largest."""
    for key, value in getattr(node, "workeroutput", {}).get("agcctl_notes", {}).items():
        _NOTES[key] = max(_NOTES.get(key, 0), value)


def pytest_terminal_summary(terminalreporter):
    if _NOTES.get("real_data_skipped"):
        _, line = _real_data_status()
        terminalreporter.write_line(
            f"NOTE: {_NOTES['real_data_skipped']} real_data tests skipped: {line}",
            yellow=True, bold=True)
    if _NOTES.get("vcan_deselected"):
        terminalreporter.write_line(
            f"NOTE: no vcan0 on this host: {_NOTES['vcan_deselected']} vcan tests were taken "
            "out of this process and run inside the QEMU guest by "
            "tests/test_vcan_in_guest.py (see docs/vcan-qemu.md)", yellow=True, bold=True)


@pytest.fixture
def cfg() -> Config:
    return Config()


def synthetic_w(n: int, seed: int = 0, scale: float = 250.0) -> np.ndarray:
    """Small ACE-like test signal: a slow and a fast AR(1) component plus a step event."""
    from scipy.signal import lfilter  # imported here: slow to import inside the vcan guest

    rng = np.random.default_rng(seed)
    fast = lfilter([0.2], [1, -0.96], rng.standard_normal(n))
    slow = lfilter([0.01], [1, -0.999], rng.standard_normal(n))
    w = scale * (fast / max(fast.std(), 1e-9) * 0.4 + slow / max(slow.std(), 1e-9))
    w[n // 3: n // 2] += scale
    return w


def write_ace_csv(path: Path, n: int, seed: int = 0) -> Path:
    """``n`` ticks of :func:`synthetic_w` at 2 s from 2026-03-01 00:00 as a canonical CSV."""
    import pandas as pd

    t = pd.date_range("2026-03-01", periods=n, freq=pd.Timedelta(seconds=2))
    pd.DataFrame({"timestamp": t.strftime("%Y-%m-%d %H:%M:%S"),
                  "ace_mw": synthetic_w(n, seed=seed)}).to_csv(path, index=False)
    return path


DYNAMICS = {"none": (0.0, 0.0), "filter+lag": (20.0, 3.0)}
"""Response settings the loop-equality tests run under: (ACE filter T_f, BES lag T_b) in s."""


def with_dynamics(cfg: Config, ace_filter_s: float, bes_lag_s: float) -> Config:
    """``cfg`` with the ACE measurement filter and the BES response lag set."""
    import dataclasses

    return dataclasses.replace(
        cfg, agc=dataclasses.replace(cfg.agc, ace_filter_time_constant_s=ace_filter_s),
        bes=dataclasses.replace(cfg.bes, response_time_constant_s=bes_lag_s))
