"""A traceback left on input: a binary file as ``data calibrate --params``.

It ended in a UnicodeDecodeError traceback (tomllib decodes the file as UTF-8 text).
"""

from __future__ import annotations

from pathlib import Path

from agcctl.cli import main


def test_a_binary_parameter_file_is_one_line(tmp_path: Path, capsys):
    params = tmp_path / "params.toml"
    params.write_bytes(bytes(range(256)) * 4)
    assert main(["data", "calibrate", "--params", str(params), "--no-fit", "--figures",
                 str(tmp_path / "figs")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"agcctl: error: {params}: not a TOML file"), err
    assert not (tmp_path / "figs").exists()
