"""Helpers shared by tests that read the real PJM files."""

from pathlib import Path

import pytest

from agcctl.data.pjm_files import DEFAULT_PJM_DIR, pjm_dir


def real_pjm_dir() -> Path:
    """The real PJM folder; its absence fails the test (never skips) saying what is missing."""
    folder = pjm_dir()
    if not (folder / "SOURCES.md").is_file():
        pytest.fail(f"real PJM data missing: {folder} (expected ../shared/data/pjm beside the "
                    f"repository, default {DEFAULT_PJM_DIR}, with the files of its SOURCES.md)",
                    pytrace=False)
    return folder
