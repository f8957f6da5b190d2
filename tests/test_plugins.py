"""Laws from outside the package: loaded with -p, AGCCTL_PLUGINS or an agcctl.laws entry point.

The law is the one of docs/controllers.md, ``docs/examples/pisoc_law.py`` (PI on the ACE with
an SoC term, gains from its ``[pisoc]`` section). Here it is loaded into this process as a
plug-in, and run by the real command line in subprocesses: as a plain module (``-p``,
``AGCCTL_PLUGINS``) and as a separately installed distribution whose entry point names it.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import write_ace_csv
from hostile_support import assert_one_line
from runtime_support import ace_signal, offline_replay, read_log, series

from agcctl.analysis import linearize, loop_report
from agcctl.cli import main
from agcctl.config import config_from_dict, load_config
from agcctl.controllers import build_controller
from agcctl.controllers.registry import LAWS, unregister_law
from agcctl.data.ace import load_ace
from agcctl.errors import PluginError
from agcctl.json_text import json_text
from agcctl.model.agc import integral_gain
from agcctl.model.loop import Plant, PlantState
from agcctl.perftable.profiles import PROFILES
from agcctl.plugins import (
    ENTRY_POINT_GROUP,
    command_line_plugins,
    law_origin,
    load_module,
    load_plugins,
)
from agcctl.sim.simulate import compiled, simulate, simulate_fast, simulate_reference
from agcctl.training.design import design, load_space
from runtime.messages import BesMessages

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "docs" / "examples"
EXAMPLE = EXAMPLES / "pisoc_law.py"
SIZE = "[bes]\npower_mw = 50.0\nduration_min = 10.0\n"  # small: the SoC term matters
GAINS = {"gentle": "[pisoc]\nkp = 0.2\nki_per_min = 0.1\nsoc_gain = 2.0\n",
         "firm": "[pisoc]\nkp = 0.6\nki_per_min = 0.5\nsoc_gain = 12.0\n"}
TRAIN_DAYS = 0.25
"""Training days of the table's run, on an ACE file of 0.375 days."""
REPLAY_TICKS = 600
VIRTUAL = ["--interface", "virtual", "--local-emulator", "--no-progress", "--lockstep"]


@pytest.fixture(scope="module")
def pisoc():
    """The example law, loaded as a plug-in into this process (and removed afterwards)."""
    sys.path.insert(0, str(EXAMPLES))
    try:
        assert load_plugins(["pisoc_law"], entry_points=False, environment=False) == ["pisoc"]
        yield sys.modules["pisoc_law"]
    finally:
        if "pisoc" in LAWS:
            unregister_law("pisoc")
        sys.modules.pop("pisoc_law", None)
        sys.path.remove(str(EXAMPLES))


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """An ACE file (0.375 days at 2 s) and the two gain sets of the law, each a config file."""
    folder = tmp_path_factory.mktemp("pisoc")
    write_ace_csv(folder / "ace.csv", 16_200, seed=11)
    for name, text in GAINS.items():
        (folder / f"{name}.toml").write_text(SIZE + text)
    return folder


def cli(*args, pythonpath=(), env=None, cwd=None, program="agcctl"):
    """The real command (``python -m agcctl``, or ``runtime``) with ``pythonpath`` in front."""
    paths = [*map(str, pythonpath), str(ROOT), os.environ.get("PYTHONPATH", "")]
    environment = {k: v for k, v in os.environ.items() if k != "AGCCTL_PLUGINS"}
    environment.update(PYTHONPATH=os.pathsep.join(p for p in paths if p), **(env or {}))
    return subprocess.run([sys.executable, "-m", program, *args], capture_output=True,
                          text=True, timeout=600, env=environment, cwd=cwd)


def installed(site: Path, dist: str, module: str, source: str, entry: str = "") -> Path:
    """A distribution as pip installs it into ``site``: its module and its .dist-info.

    Written by hand (pip would need the ``wheel`` package and an index to build one); the
    entry points are read from ``entry_points.txt`` by :mod:`importlib.metadata` exactly
    as for a distribution installed by pip.
    """
    site.mkdir(parents=True, exist_ok=True)
    (site / f"{module}.py").write_text(source)
    info = site / f"{dist.replace('-', '_')}-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(
        f"[{ENTRY_POINT_GROUP}]\n{entry or module.removeprefix('agcctl_')} = {module}\n")
    (info / "RECORD").write_text(f"{module}.py,,\n")
    return site


def expected_regd(frame: pd.DataFrame, cfg) -> np.ndarray:
    """RegD of the PI-with-SoC law on the logged P_ace, I and SoC, with ``cfg``'s gains."""
    g = cfg.law_section("pisoc")
    ki = integral_gain(g.ki_per_min, cfg.agc.integral_time_s)
    u = (-g.kp * frame["p_ace"] - ki * frame["integral"]
         + g.soc_gain * (frame["soc"] - cfg.bes.energy_mwh / 2))
    return np.clip(u, -cfg.bes.power_mw, cfg.bes.power_mw).to_numpy()


def run(cfg, w):
    plant = Plant.from_config(cfg)
    return simulate_fast(build_controller(cfg, "pisoc"), w, plant, PlantState.from_config(cfg))


@pytest.mark.parametrize("page", ["controllers.md", "tutorial.md"])
def test_the_docs_show_the_example_module_verbatim(page):
    text = (ROOT / "docs" / page).read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert EXAMPLE.read_text(encoding="utf-8") in blocks


def test_one_class_runs_every_gain_set_a_config_gives(pisoc, files):
    w = ace_signal(1200, seed=7) * 0.6
    results = {}
    for name in GAINS:
        cfg = load_config(files / f"{name}.toml")
        controller = build_controller(cfg, "pisoc")
        assert type(controller) is pisoc.PisocController and compiled(controller)
        assert type(controller.params) is pisoc.PisocParams
        sim = run(cfg, w)
        np.testing.assert_array_equal(sim["regd"], expected_regd(sim.frame(), cfg))
        results[name] = sim
    assert not np.array_equal(results["gentle"]["regd"], results["firm"]["regd"])
    cfg = load_config(files / "firm.toml")
    ref = simulate_reference(build_controller(cfg, "pisoc"), w, Plant.from_config(cfg),
                             PlantState.from_config(cfg))
    np.testing.assert_array_equal(results["firm"].data, ref.data)


def test_without_a_section_the_declared_defaults_apply(pisoc):
    cfg = config_from_dict({"bes": {"power_mw": 50.0, "duration_min": 10.0}})
    assert cfg.law_section("pisoc") == pisoc.PisocConfig()
    assert build_controller(cfg, "pisoc").params.kp == 0.5


@pytest.mark.parametrize("text, expect", [
    ("[pisoc]\nkq = 0.2\n", "pisoc.kq: unknown key; expected one of ki_per_min, kp, soc_gain"),
    ("[pisoc]\nkp = -0.2\n", "pisoc.kp = -0.2: expected a number >= 0 up to 1e6"),
    ("[pisoc]\nsoc_gain = \"high\"\n", "pisoc.soc_gain = 'high': expected a number"),
    ("[pisoc]\nki_per_min = nan\n", "pisoc.ki_per_min = nan: expected a finite number"),
])
def test_a_bad_key_or_value_of_the_law_section_is_one_line_and_exit_2(
        pisoc, files, tmp_path, capsys, text, expect):
    config = tmp_path / "bad.toml"
    config.write_text(SIZE + text)
    out = tmp_path / "out"
    code = main(["-p", "pisoc_law", "simulate", "--controller", "pisoc", "--config",
                 str(config), "--data", str(files / "ace.csv"), "--out", str(out)])
    assert code == 2 and not out.exists()
    assert_one_line(capsys.readouterr().err, f"{config}: {expect}")


def test_laws_and_config_keys_list_the_law_and_where_it_came_from(pisoc, capsys):
    with pytest.raises(SystemExit, match="0"):
        main(["--help"])
    assert "pisoc (-p pisoc_law)" in " ".join(capsys.readouterr().out.split())
    assert main(["laws"]) == 0
    out = capsys.readouterr().out
    assert "pisoc: -p pisoc_law - PI on the ACE with a state-of-charge term" in out
    assert "pjm: built-in" in out and "states: regd_fast, regd_energy" in out
    assert re.search(r"pisoc\.soc_gain +8\.0 +MW/MWh +recharge gain K_e", out)
    assert main(["config-keys"]) == 0
    keys = capsys.readouterr().out
    assert re.search(r"pisoc\.kp +0\.5 +1 +proportional gain K_p on P_ace .*"
                     r"\[law pisoc: -p pisoc_law\]", keys)
    assert keys.index("lookup.kp") < keys.index("pisoc.kp")
    assert law_origin("lqr") == "built-in"


def test_a_section_without_its_plug_in_names_the_way_to_load_it(tmp_path):
    with pytest.raises(ValueError, match=r"x\.toml: unknown section \[nolaw\]; .* needs its "
                       r"plug-in: -p MODULE, AGCCTL_PLUGINS or an agcctl\.laws entry point"):
        config_from_dict({"bes": {"power_mw": 1.0, "duration_min": 1.0}, "nolaw": {}}, "x.toml")


@pytest.mark.parametrize("argv, modules", [
    (["-p", "a", "-pb", "simulate", "-p", "c"], ["a", "b"]),
    (["--version"], []),
    (["-p"], []),
    (["laws", "-p", "a"], []),
    (["-p", "no:pisoc", "-p=x", "laws"], ["no:pisoc", "x"]),
])
def test_only_the_global_p_options_name_plugins(argv, modules):
    assert command_line_plugins(argv) == modules


def test_a_module_that_cannot_be_imported_is_one_line_and_exit_2(tmp_path, capsys,
                                                                 monkeypatch):
    (tmp_path / "broken_law.py").write_text("import math\n\nSLOPE = 1 / 0\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    assert main(["-p", "nosuch_law_module", "laws"]) == 2
    assert_one_line(capsys.readouterr().err, "-p nosuch_law_module: cannot import "
                    "nosuch_law_module: no module named 'nosuch_law_module' (install it, or "
                    "put its folder on PYTHONPATH")
    assert main(["-p", "laws/my_law.py", "laws"]) == 2
    assert_one_line(capsys.readouterr().err, "-p laws/my_law.py: 'laws/my_law.py' is not a "
                    "module name")
    assert main(["-p", "broken_law", "laws"]) == 2
    assert_one_line(capsys.readouterr().err, "-p broken_law: cannot import broken_law: "
                    f"ZeroDivisionError: division by zero ({tmp_path / 'broken_law.py'}, "
                    "line 3)")
    monkeypatch.setenv("AGCCTL_PLUGINS", "math, nosuch_law_module")
    with pytest.raises(PluginError, match=r"^AGCCTL_PLUGINS=math, nosuch_law_module "
                       r"\(nosuch_law_module\): cannot import nosuch_law_module: no module"):
        load_plugins(entry_points=False)
    with pytest.raises(PluginError, match="-p x: cannot import x.y: no module named 'x'"):
        load_module("x.y", "-p x")


def ok(result: subprocess.CompletedProcess) -> str:
    """The standard output of a command that succeeded."""
    assert result.returncode == 0, result.stderr
    return result.stdout


ORIGINS = {  # how each command line loads the law: a plain module or a distribution
    "module": {"simulate": ["-p", "pisoc_law"], "analyze": "AGCCTL_PLUGINS",
               "table": ["-p", "pisoc_law"], "replay": ["-p", "pisoc_law"],
               "tune": ["-p", "pisoc_law"]},
    "distribution": {},  # its agcctl.laws entry point: nothing to name
}


@pytest.fixture(params=list(ORIGINS))
def origin(request, tmp_path):
    """A command line runner that finds the law in a plain module or in a distribution."""
    if request.param == "module":
        path = EXAMPLES
    else:
        path = installed(tmp_path / "site", "agcctl-pisoc", "agcctl_pisoc", EXAMPLE.read_text())
    loading = ORIGINS[request.param]

    def command(name, *args, program="agcctl"):
        how = loading.get(name, [])
        env = {"AGCCTL_PLUGINS": "pisoc_law"} if how == "AGCCTL_PLUGINS" else {}
        prefix = [] if how == "AGCCTL_PLUGINS" else how
        return ok(cli(*prefix, name, *args, pythonpath=[path], env=env, program=program))

    command.origin = request.param
    return command


def test_a_plug_in_law_is_simulated_analyzed_tuned_tabled_and_replayed_with_its_gains(
        pisoc, files, origin, tmp_path):
    from agcctl.mpc.run import objective  # cvxpy/OSQP
    from agcctl.perftable.run import test_metrics

    firm, gentle = files / "firm.toml", files / "gentle.toml"
    data = ["--data", str(files / "ace.csv"), "--split", "all"]
    cfg = load_config(firm)
    w = load_ace(str(files / "ace.csv"), "all").values

    # simulate: the law with the gains of the config file, as this process runs it
    out = tmp_path / "sim"
    said = origin("simulate", "--controller", "pisoc", "--config", str(firm), *data,
                  "--out", str(out))
    assert "pisoc" in said
    frame = pd.read_parquet(out / "series.parquet")
    np.testing.assert_array_equal(frame["w"], w)
    np.testing.assert_array_equal(frame["regd"], expected_regd(frame, cfg))
    np.testing.assert_array_equal(frame.to_numpy().T, run(cfg, w).data)

    # analyze: the linear loop of the same law and gains
    report = json.loads(origin("analyze", "--controller", "pisoc", "--config", str(firm),
                               "--json"))
    expected = json.loads(json_text(loop_report(linearize(
        build_controller(cfg, "pisoc"), Plant.from_config(cfg), report["soc_fraction"]))))
    assert report["controller"] == "pisoc" and len(report["poles"]) >= 4
    assert {key: report[key] for key in expected} == expected

    # tune: gains designed on the training split, written as a config file with [pisoc]
    space = tmp_path / "space.toml"
    space.write_text("[parameters.kp]\ngrid = [0.2, 0.6]\n[parameters.soc_gain]\n"
                     "grid = [2.0, 12.0]\n")
    chosen = tmp_path / "tune" / "chosen.toml"
    origin("tune", "--controller", "pisoc", "--config", str(firm), "--data",
           str(files / "ace.csv"), "--train-days", str(TRAIN_DAYS), "--space", str(space),
           "--out", str(chosen), "--no-progress")
    w_train = PROFILES["quick"].split(files / "ace.csv", TRAIN_DAYS).train.values
    expected = design(cfg, w_train, load_space(space, cfg, "pisoc"))
    assert json.loads((tmp_path / "tune" / "chosen-candidates.json").read_text()) == json.loads(
        json.dumps(expected.to_dict()))
    assert load_config(chosen).law_section("pisoc") == expected.config.law_section("pisoc")

    # table: columns of the law's two gain sets, with their regrets against the MPC
    out = tmp_path / "table"
    text = origin("table", "--profile", "quick", "--data", str(files / "ace.csv"),
                  "--train-days", str(TRAIN_DAYS), "--sizes", str(firm), "--soc-weights", "100",
                  "--no-progress", "--no-designed", "--no-cache", "--controller", "pisoc",
                  "--controller", f"pisoc={gentle}", "--with-mpc", "--mpc-days", "0.002",
                  "--out", str(out))
    assert "regret pisoc-gentle" in text
    row = json.loads((out / "table.json").read_text())["rows"][0]
    assert row["columns"] == {"pisoc": {"controller": "pisoc", "config": "firm"},
                              "pisoc-gentle": {"controller": "pisoc", "config": "gentle"}}
    split = PROFILES["quick"].split(files / "ace.csv", TRAIN_DAYS)
    mpc = row["metrics"]["mpc"]
    ticks = int(mpc["ticks"])
    for column, config in (("pisoc", firm), ("pisoc-gentle", gentle)):
        column_cfg = load_config(config)
        assert row["metrics"][column] == test_metrics(column_cfg, split.test.pieces(), "pisoc")
        result = simulate(build_controller(column_cfg, "pisoc"), split.test.pieces()[0][:ticks],
                          Plant.from_config(column_cfg), PlantState.from_config(column_cfg))
        j = objective(result, row["soc_weight"], column_cfg.bes.energy_mwh)
        assert mpc[f"objective_{column}"] == j
        assert mpc[f"regret_{column}"] == pytest.approx((j - mpc["objective"]) / mpc["objective"])
    assert row["metrics"]["pisoc"] != row["metrics"]["pisoc-gentle"]

    # replay lock-step over the message set (the runtime's own entry point for the module):
    # bit for bit the quantized simulation
    out = tmp_path / "replay"
    program = "runtime" if origin.origin == "module" else "agcctl"
    text = origin("replay", "--controller", "pisoc", "--config", str(firm), *data, "--ticks",
                  str(REPLAY_TICKS), "--channel", f"pisoc-{origin.origin}", "--out", str(out),
                  *VIRTUAL, program=program)
    assert "pisoc" in text
    rows = read_log(out / "ticks.csv")
    assert len(rows) == REPLAY_TICKS
    np.testing.assert_array_equal(series(rows), offline_replay(
        cfg, "pisoc", w[:REPLAY_TICKS], BesMessages()).data)
    assert json.loads((out / "summary.json").read_text())["faults"] == 0


def test_the_laws_listing_says_where_a_plug_in_law_came_from(pisoc, tmp_path):
    r = cli("laws", pythonpath=[EXAMPLES], env={"AGCCTL_PLUGINS": "pisoc_law"})
    assert "pisoc: AGCCTL_PLUGINS=pisoc_law (pisoc_law) - PI on the ACE" in ok(r)
    assert "pisoc.soc_gain" in r.stdout
    r = cli("-p", "pisoc_law", "laws", pythonpath=[EXAMPLES], program="runtime")
    assert r.returncode == 2 and "invalid choice: 'laws'" in r.stderr  # replay, emulator only
    site = installed(tmp_path / "site", "agcctl-pisoc", "agcctl_pisoc", EXAMPLE.read_text())
    assert "pisoc: entry point pisoc from agcctl-pisoc 0.1 - PI on the ACE" in ok(
        cli("laws", pythonpath=[site]))
    for program, command in (("agcctl", "simulate"), ("runtime", "replay")):
        text = " ".join(ok(cli(command, "--help", pythonpath=[site], program=program)).split())
        assert "a registered law: lookup, lqr, pjm, pisoc (default lookup;" in text


def test_a_broken_entry_point_is_one_line_naming_it_and_can_be_skipped(tmp_path):
    site = installed(tmp_path / "site", "agcctl-broken", "agcctl_broken",
                     "raise RuntimeError('no licence file')\n")
    r = cli("laws", pythonpath=[site])
    assert r.returncode == 2
    assert_one_line(r.stderr, "entry point broken = 'agcctl_broken' (agcctl.laws of "
                    "agcctl-broken 0.1): cannot import agcctl_broken: RuntimeError: no "
                    "licence file", "(skip it with -p no:broken)")
    r = cli("-p", "no:broken", "laws", pythonpath=[site])
    assert r.returncode == 0 and "pjm: built-in" in r.stdout


def test_worker_processes_load_the_plug_ins_of_the_command(pisoc):
    from agcctl.controllers.registry import get_law
    from agcctl.parallel import LocalExecutor
    from agcctl.plugins import loaded_modules

    assert ("pisoc_law", "-p pisoc_law") in loaded_modules()
    # get_law in two spawned interpreters: each knows the law only by loading the plug-in
    found = LocalExecutor(2).map(get_law, [], [("pisoc",), ("pisoc",)], [1, 1], "laws",
                                 False, processes=True)
    assert found == [pisoc.PisocController, pisoc.PisocController]
