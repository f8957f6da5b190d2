"""The ``real_data`` marker: skipped without the real PJM files, failed when they are required.

Each case runs pytest in a subprocess on a tiny generated test file, with the project's
configuration and tests/conftest.py, and ``$AGCCTL_PJM_DATA`` pointing to a temp folder.
"""

import os
import subprocess
import sys
from pathlib import Path

import pytest
from tests_support import REQUIRE_REAL_DATA_ENV, real_files

ROOT = Path(__file__).resolve().parents[1]

TINY = '''
import pytest


@pytest.mark.real_data
def test_needs_the_real_files():
    pass


def test_plain():
    pass
'''


def run_pytest(tmp_path: Path, folder: Path, require: bool,
               *options: str) -> tuple[int, str]:
    test_file = tmp_path / "test_tiny_real_data.py"
    test_file.write_text(TINY)
    env = {k: v for k, v in os.environ.items() if k != REQUIRE_REAL_DATA_ENV}
    env["AGCCTL_PJM_DATA"] = str(folder)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT / "tests"),
                                                      env.get("PYTHONPATH")]))
    if require:
        env[REQUIRE_REAL_DATA_ENV] = "1"
    cmd = [sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "-p", "conftest",
           "-c", str(ROOT / "pyproject.toml"), "--rootdir", str(ROOT), "-rs", *options,
           str(test_file)]
    proc = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=300)
    return proc.returncode, proc.stdout + proc.stderr


@pytest.fixture
def empty(tmp_path) -> Path:
    folder = tmp_path / "pjm"
    folder.mkdir()
    return folder


def test_skipped_with_one_line_without_the_files(tmp_path, empty):
    code, out = run_pytest(tmp_path, empty, require=False)
    assert code == 0, out
    assert "1 passed, 1 skipped" in out, out
    line = f"real PJM files missing: {empty} (put shared/data/pjm beside the repository"
    assert f"real_data tests are SKIPPED: {line}" in out, out  # header
    assert f"NOTE: 1 real_data tests skipped: {line}" in out, out  # summary
    assert "README 'Real PJM data'" in out, out


def test_the_notes_come_through_pytest_xdist_workers(tmp_path, empty):
    # the README runs the tests with -n auto: workers collect, the controller prints
    code, out = run_pytest(tmp_path, empty, False, "-n", "2")
    assert code == 0, out
    assert "1 passed, 1 skipped" in out and "created: 2/2 workers" in out, out
    line = f"real PJM files missing: {empty} (put shared/data/pjm beside the repository"
    assert f"real_data tests are SKIPPED: {line}" in out, out
    assert f"NOTE: 1 real_data tests skipped: {line}" in out, out
    code, out = run_pytest(tmp_path, empty, True, "-n", "2")
    assert code != 0 and f"real PJM files missing: {empty} (" in out, out
    assert " passed" not in out, out


def test_failed_when_required(tmp_path, empty):
    code, out = run_pytest(tmp_path, empty, require=True)
    assert code == pytest.ExitCode.USAGE_ERROR, out
    assert f"ERROR: real PJM files missing: {empty} (" in out, out
    assert f"[{REQUIRE_REAL_DATA_ENV}=1]" in out and " passed" not in out, out


def test_run_when_the_files_are_there(tmp_path, empty):
    for name in real_files():
        (empty / name).write_bytes(b"")
    code, out = run_pytest(tmp_path, empty, require=True)
    assert code == 0, out
    assert "2 passed" in out and f"real PJM data: {empty}: real_data tests run" in out, out


def test_partial_folder_names_the_missing_files(tmp_path, empty):
    names = real_files()
    for name in names[1:]:
        (empty / name).write_bytes(b"")
    code, out = run_pytest(tmp_path, empty, require=False)
    assert code == 0 and "1 passed, 1 skipped" in out, out
    assert f"real PJM files missing: {empty} lacks {names[0]} (" in out, out
