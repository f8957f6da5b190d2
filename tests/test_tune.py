"""Gain design for any law: the search, the designed gains as one use of it, ``agcctl tune``.

The designed gains' search is checked against the algorithm written out here from its
pieces (train per w_e, radii, indices, the knee of the stable front), bit for bit; the
command line against the library; the choice against a change of the test days.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import re
import tomllib
from typing import NamedTuple

import numba
import numpy as np
import pandas as pd
import pytest
from conftest import synthetic_w
from law_support import registered

from agcctl.cli import main
from agcctl.config import GAIN, config_field, load_config
from agcctl.controllers import build_controller
from agcctl.controllers.base import AgcController
from agcctl.controllers.lookup import with_lookup_gains
from agcctl.errors import ConfigError, TrainingError
from agcctl.model.plant import clip
from agcctl.training.design import (
    Parameter,
    SearchSpace,
    config_text,
    design,
    loop_radii,
    space_from_dict,
)
from agcctl.training.gains import tune_gains
from agcctl.training.train import train, train_weights
from agcctl.training.tuning import knee_distance, loop_indices, pareto_mask

SIZE = "size-400mw-15min"
TRAIN_TICKS = 43_200  # one day at 2 s

# the lookup law with its constant f_SoC: a law without training, cheap to run
CONSTANT_SPACE = """
rule = "cost"
soc_weight = 60
[parameters.kp]
grid = [0.25, 0.5, 1.0]
[parameters.constant_gain]
grid = [2.0, 8.0]
bounds = [0.5, 40.0]
[optimizer]
max_evaluations = 8
"""

FSOC_SPACE = """
rule = "knee"
[parameters.kp]
grid = [0.5, 1.0]
[parameters.ki_per_min]
grid = [0.8]
[fsoc]
soc_weights = [10.0, 100.0]
stride = 60
"""


@pytest.fixture(scope="module")
def cfg():
    return load_config(SIZE)


@pytest.fixture(scope="module")
def w():
    return synthetic_w(TRAIN_TICKS, seed=4)


def designed_by_hand(cfg, w, kp_grid, ki_grid, weights, stride, bound):
    """The designed gains' algorithm from its pieces: (points, chosen (K^D_p, K^D_I, w_e))."""
    points = []
    for kp, ki in itertools.product(kp_grid, ki_grid):
        gains = with_lookup_gains(cfg, kp, ki)
        pre = loop_radii(gains, "lookup", np.full(cfg.lookup.bins, cfg.training.reference_gain))
        tables = []
        if pre[0] < 1.0 and pre[1] <= bound:
            tables = [t.f_soc for t in train_weights(gains, w, soc_weights=weights,
                                                     stride=stride)]
        for i, we in enumerate(weights):
            radii, ran, indices = pre, False, (np.nan, np.nan)
            if tables:
                radii, ran = loop_radii(gains, "lookup", tables[i]), True
                indices = loop_indices(gains, w, "lookup", tables[i])
            points.append((kp, ki, we, *radii, radii[0] < 1.0 and radii[1] <= bound, ran,
                           *indices))
    usable = np.array([p[5] and p[6] for p in points])
    indices = np.array([p[7:9] for p in points])
    front = usable.copy()
    front[usable] = pareto_mask(indices[usable, 0], indices[usable, 1])
    scores = np.full(len(points), np.nan)
    scores[usable] = knee_distance(indices[usable], front[usable])
    best = points[int(np.nanargmin(scores))]
    return [(*p, s) for p, s in zip(points, scores)], best[:3]


def test_the_designed_gains_are_the_search_bit_for_bit(cfg, w):
    grids = dict(kp_grid=[0.5, 1.0], ki_grid=[0.4, 0.8], soc_weights=[10.0, 100.0])
    result = tune_gains(cfg, w, **grids, stride=60, max_fast_radius=0.9)
    points, chosen = designed_by_hand(cfg, w, *grids.values(), 60, 0.9)
    got = [(p.kp, p.ki_per_min, p.soc_weight, p.spectral_radius, p.fast_radius, p.stable,
            p.trained, p.ace2_mean, p.e2_mean, p.score) for p in result.points]
    np.testing.assert_array_equal(np.array(got, dtype=float), np.array(points, dtype=float))
    assert (result.kp, result.ki_per_min, result.soc_weight) == chosen
    assert result.trainings == 4  # K^D_p = 1 is refused before training (2 K^D_I × 2 w_e)


def constant_space(cfg, text=CONSTANT_SPACE):
    return space_from_dict(tomllib.loads(text), cfg, "lookup", "space.toml")


def test_the_cost_rule_takes_the_least_j_and_the_optimizer_improves_on_the_grid(cfg, w):
    result = design(cfg, w, constant_space(cfg))
    grid = [c for c in result.candidates if c.stage == "grid"]
    assert len(grid) == 6 and [c.values for c in grid] == list(
        itertools.product([0.25, 0.5, 1.0], [2.0, 8.0]))
    assert not any(c.stable or c.evaluated for c in grid if c.values[0] == 1.0)
    usable = [c for c in result.candidates if c.usable]
    best = result.best
    assert best.cost == min(c.cost for c in usable)
    assert best.cost < min(c.cost for c in grid if c.usable)  # the optimizer found better
    assert best.stage == "optimizer" and 0.5 <= best.values[1] <= 40.0
    for c in usable:  # J is the paper's, from the loop's own indices on the training data
        assert c.cost == c.ace2_mean + 60.0 * c.e2_mean
    again = loop_indices(result.config, w, "lookup")
    assert again == (best.ace2_mean, best.e2_mean)
    assert (result.config.lookup.kp, result.config.lookup.constant_gain) == best.values
    assert len({c.values for c in result.candidates}) == len(result.candidates)  # no reruns


def test_powell_crosses_refused_points_within_the_bounds(cfg, recwarn):
    text = CONSTANT_SPACE.replace("grid = [0.25, 0.5, 1.0]", "grid = [0.5]\nbounds = [0.0, 1.5]")
    text = text.replace("max_evaluations = 8", 'method = "Powell"\nmax_evaluations = 12')
    result = design(cfg, synthetic_w(20_000, seed=3), constant_space(cfg, text))
    ran = [c for c in result.candidates if c.stage == "optimizer"]
    assert 0 < len(ran) <= 12 and any(not c.stable for c in ran)  # K^D_p near 1: refused
    assert all(0.0 <= c.values[0] <= 1.5 and 0.5 <= c.values[1] <= 40.0 for c in ran)
    assert result.best.usable and result.best.cost < result.candidates[0].cost
    assert not [str(w.message) for w in recwarn]


def test_the_written_config_reads_back_as_the_chosen_one(cfg, w, tmp_path):
    result = design(cfg, w, constant_space(cfg))
    path = tmp_path / "chosen.toml"
    path.write_text(config_text(result.config, ["a comment"]), encoding="utf-8")
    back = load_config(path)
    assert {k: v for k, v in vars(back).items() if k != "name"} == {
        k: v for k, v in vars(result.config).items() if k != "name"}
    assert build_controller(back, "lookup").params == build_controller(
        result.config, "lookup").params


def test_a_programmatic_parameter_takes_the_declared_range(cfg):
    assert Parameter.of("lookup", "kp", [0.5]).bounds == (0.0, 1e6)
    with pytest.raises(ConfigError, match=r"\[lookup\] has no float key 'bins'"):
        Parameter.of("lookup", "bins", [10])
    space = SearchSpace("lookup", (Parameter.of("lookup", "kp", [1.0]),), "cost", 60.0, 0.9)
    with pytest.raises(TrainingError, match=r"no stable gains: lookup\.kp in \[1\.0\]"):
        design(cfg, synthetic_w(2000), space)


# ---------------------------------------------------------------------- the command line
def ace_csv(path, train, test):
    values = np.concatenate([train, test])
    t = pd.date_range("2026-03-01", periods=values.size, freq=pd.Timedelta(seconds=2))
    pd.DataFrame({"timestamp": t.strftime("%Y-%m-%d %H:%M:%S"), "ace_mw": values}).to_csv(
        path, index=False)
    return path


def tune(tmp_path, data, space_text, name, *extra):
    space = tmp_path / f"{name}-space.toml"
    space.write_text(space_text, encoding="utf-8")
    out = tmp_path / name / "chosen.toml"
    code = main(["tune", "--config", SIZE, "--data", str(data), "--train-days", "1",
                 "--space", str(space), "--out", str(out), "--no-progress", *extra])
    assert code == 0
    text = out.read_text(encoding="utf-8")
    return out, tomllib.loads(text), json.loads(
        (out.parent / "chosen-candidates.json").read_text(encoding="utf-8"))


def test_the_chosen_gains_do_not_change_when_the_test_days_change(tmp_path, w, capsys):
    short = ace_csv(tmp_path / "a.csv", w, synthetic_w(21_600, seed=5))
    long = ace_csv(tmp_path / "b.csv", w, 3.0 * synthetic_w(43_200, seed=6))
    other = ace_csv(tmp_path / "c.csv", synthetic_w(TRAIN_TICKS, seed=9),
                    synthetic_w(21_600, seed=5))
    _, first, cand_a = tune(tmp_path, short, CONSTANT_SPACE, "a")
    _, second, cand_b = tune(tmp_path, long, CONSTANT_SPACE, "b")
    _, third, cand_c = tune(tmp_path, other, CONSTANT_SPACE, "c")
    assert first == second and cand_a == cand_b
    assert cand_c["candidates"] != cand_a["candidates"]  # the training days do count
    assert third["bes"] == first["bes"]
    chosen = cand_a["chosen"]
    assert (first["lookup"]["kp"], first["lookup"]["constant_gain"]) == (
        chosen["kp"], chosen["constant_gain"])
    out = capsys.readouterr().out
    assert "chosen: lookup.kp = " in out and "wrote " in out


def test_the_lookup_design_writes_its_trained_f_soc_and_equals_the_library(tmp_path, cfg, w):
    data = ace_csv(tmp_path / "a.csv", w, synthetic_w(21_600, seed=5))
    out, written, candidates = tune(tmp_path, data, FSOC_SPACE, "lookup", "--stride", "30")
    expected = tune_gains(cfg, w, kp_grid=[0.5, 1.0], ki_grid=[0.8], soc_weights=[10, 100],
                          stride=60, max_fast_radius=0.9)
    assert (written["lookup"]["kp"], written["lookup"]["ki_per_min"]) == (expected.kp,
                                                                          expected.ki_per_min)
    assert candidates["chosen"]["soc_weight"] == expected.soc_weight
    assert (out.parent / "chosen-pareto.png").stat().st_size > 0
    chosen = load_config(out)
    table = train(with_lookup_gains(cfg, expected.kp, expected.ki_per_min), w,
                  soc_weight=expected.soc_weight, stride=30)
    controller = build_controller(chosen, "lookup")  # lookup.fsoc_file names the table
    np.testing.assert_array_equal(controller.table, table.f_soc)
    tune(tmp_path, data, CONSTANT_SPACE, "lookup")  # the same OUT, a space without f_SoC
    assert not (out.parent / "chosen-fsoc.npz").exists()
    assert load_config(out).lookup.fsoc_file == ""


@pytest.mark.parametrize("text, message", [
    ('rule = "best"\n[parameters.kp]\ngrid = [0.5]\n',
     r"space\.toml: rule = 'best': expected one of cost, knee"),
    ("[parameters.kpp]\ngrid = [0.5]\n",
     r"space\.toml: parameters\.kpp: \[lookup\] has no float key 'kpp' with a range; "
     r"expected one of kp, ki_per_min, constant_gain"),
    ("[parameters.kp]\ngrid = [0.5, -1.0]\n",
     r"space\.toml: parameters\.kp\.grid\[1\] = -1\.0: expected a number >= 0"),
    ("[parameters.kp]\ngrid = [0.5]\nbounds = [0.2, 0.4]\n",
     r"space\.toml: parameters\.kp\.grid: 0\.5 lies outside bounds = \[0\.2, 0\.4\]"),
    ("[parameters.kp]\nbounds = [0.2, 1.2]\n",
     r"space\.toml: parameters\.kp: expected a grid, or an \[optimizer\] section"),
    ("[parameters.kp]\nbounds = [0.2, 0.4]\n[optimizer]\n",
     r"space\.toml: parameters\.kp\.bounds = \[0\.2, 0\.4\]: the config's lookup\.kp = 1\.0 "
     r"\(the optimizer's start\) lies outside them"),
    ('rule = "knee"\n[parameters.kp]\ngrid = [0.5]\n[optimizer]\n',
     r"space\.toml: optimizer: expected rule = \"cost\""),
    ('[parameters.kp]\ngrid = [0.5]\n[optimizer]\nmethod = "BFGS"\n',
     r"space\.toml: optimizer\.method = 'BFGS': expected one of Nelder-Mead, Powell"),
    ('[parameters.kp]\ngrid = [0.5]\n[fsoc]\nsoc_weights = [10, "a"]\n',
     r"space\.toml: fsoc\.soc_weights\[1\] = 'a': expected a number >= 0"),
    ("[parameters.kp]\ngrid = [0.5]\n[fsoc]\nstride = 0\n",
     r"space\.toml: fsoc\.stride = 0: expected a positive integer"),
    ("soc_weights = 3\n[parameters.kp]\ngrid = [0.5]\n",
     r"space\.toml: soc_weights: unknown key; expected one of rule, soc_weight"),
    ("", r"space\.toml: \[parameters\]: expected at least one \[parameters\.KEY\] table"),
    ("[parameters.kp\n", r"space\.toml: not valid TOML"),
])
def test_a_bad_space_file_is_one_line_naming_file_and_key(tmp_path, capsys, text, message):
    space = tmp_path / "space.toml"
    space.write_text(text, encoding="utf-8")
    out = tmp_path / "out" / "chosen.toml"
    assert main(["tune", "--config", SIZE, "--space", str(space), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("agcctl: error: ")
    assert re.search(message, err), err
    assert not out.parent.exists()


def test_a_law_other_than_lookup_needs_a_space_and_fsoc_is_lookup_only(tmp_path, capsys, cfg):
    assert main(["tune", "--controller", "lqr", "--out", str(tmp_path / "x.toml")]) == 2
    assert "--space FILE is needed" in capsys.readouterr().err
    with pytest.raises(ConfigError, match=r"s\.toml: \[fsoc\]: only the lookup law"):
        space_from_dict({"parameters": {"q_soc": {"grid": [1.0]}}, "fsoc": {}}, cfg, "lqr",
                        "s.toml")
    assert main(["tune", "--out", str(tmp_path / "x.txt")]) == 2
    assert "expected a file ending in .toml" in capsys.readouterr().err


# ---------------------------------------------------------------------- a law of one's own
@dataclasses.dataclass(frozen=True)
class SocTermConfig:
    kp: float = config_field(0.5, "1", "RegD per MW of P_ace", GAIN)
    ke: float = config_field(5.0, "MW/MWh", "RegD per MWh of SoC above half", GAIN)


class SocTermParams(NamedTuple):
    kp: float
    ke: float
    half_mwh: float
    regd_cap_mw: float


@numba.njit
def soc_term_law(p_ace, integral, soc, rega, p_agc, s0, s1, p, table):
    return clip(-p.kp * p_ace + p.ke * (soc - p.half_mwh), p.regd_cap_mw), s0, s1


class SocTermController(AgcController):
    name = "socterm"
    law = soc_term_law
    params_type = SocTermParams
    config_type = SocTermConfig

    @classmethod
    def from_config(cls, cfg, agc, table=None):
        cls.refuse_table(table)
        section = cfg.law_section(cls.name)
        return cls(agc, SocTermParams(section.kp, section.ke, 0.5 * cfg.bes.energy_mwh,
                                      cfg.bes.power_mw))


@pytest.fixture
def socterm():
    yield from registered(SocTermController)


SOCTERM_SPACE = """
[parameters.kp]
grid = [0.25, 0.5, 1.5]
[parameters.ke]
grid = [2.0, 10.0]
bounds = [0.0, 50.0]
[optimizer]
max_evaluations = 6
"""


def test_a_law_of_ones_own_is_tuned_and_its_section_read_by_simulate(tmp_path, w, socterm,
                                                                      capsys):
    data = ace_csv(tmp_path / "a.csv", w, synthetic_w(21_600, seed=5))
    out, written, candidates = tune(tmp_path, data, SOCTERM_SPACE, "own", "--controller",
                                    "socterm")
    chosen = candidates["chosen"]
    assert written["socterm"] == {"kp": chosen["kp"], "ke": chosen["ke"]}
    assert chosen["kp"] != 1.5  # a tick-rate pole near -1.5: refused
    assert not any(c["stable"] for c in candidates["candidates"] if c["kp"] == 1.5)
    cfg = load_config(out)
    assert cfg.law_section("socterm") == SocTermConfig(chosen["kp"], chosen["ke"])
    best = next(c for c in candidates["candidates"]
                if (c["kp"], c["ke"]) == (chosen["kp"], chosen["ke"]))
    assert loop_indices(cfg, w, "socterm") == (best["ace2_mean"], best["e2_mean"])
    capsys.readouterr()
    train_only = ace_csv(tmp_path / "train.csv", w, np.zeros(0))
    assert main(["simulate", "--controller", "socterm", "--config", str(out), "--data",
                 str(train_only), "--out", str(tmp_path / "sim")]) == 0
    metrics = json.loads((tmp_path / "sim" / "metrics.json").read_text())["metrics"]
    assert metrics["ace2_mean"] + 60.0 * metrics["e2_mean"] == pytest.approx(chosen["cost"],
                                                                            rel=1e-12)
