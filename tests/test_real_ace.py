"""ACE from the real RegD days with a modelled RegA, and the real-data splits."""

import numpy as np
import pandas as pd
import pytest
from tests_support import real_pjm_dir

from agcctl.cli import main
from agcctl.config import Config
from agcctl.controllers import build_controller
from agcctl.data.eras import PRE_2017_PJM, era_of_day
from agcctl.data.readers import read_signals
from agcctl.data.real_ace import real_ace, real_data_splits
from agcctl.data.synthetic import generate_ace, load_synthetic_params
from agcctl.model.loop import Plant, PlantState
from agcctl.sim.simulate import simulate


@pytest.mark.parametrize("day", ["2016-03-01", "2020-07-16"])
def test_surrogate_regd_gives_back_the_surrogate_ace(day):
    # with the surrogate's own RegD in place of the real one, nothing is replaced
    cfg, seed = Config(), 7
    start = pd.Timestamp(day)
    params = load_synthetic_params(era_of_day(start).params_path)
    loop = era_of_day(start).loop_config(cfg)
    assert (loop.pjm == PRE_2017_PJM) == (start.year == 2016)
    n = 6000
    w_s = generate_ace(params, n * 2.0 / 86400, seed + start.toordinal())
    sim = simulate(build_controller(loop, "pjm"), w_s, Plant.from_config(loop),
                   PlantState.from_config(loop))
    regd = pd.Series(sim["regd"] / cfg.bes.power_mw,
                     index=pd.date_range(start, periods=n, freq="2s"))
    out = real_ace(regd, cfg, None, seed)  # each day's era's surrogate
    np.testing.assert_allclose(out["ace_mw"].to_numpy(), w_s, atol=1e-6)


def test_real_regd_replaces_the_surrogate_bes_response():
    cfg, params = Config(), load_synthetic_params()
    n = 3000
    regd = pd.Series(0.5 * np.sin(np.arange(n) / 40.0),
                     index=pd.date_range("2020-07-16", periods=n, freq="2s"))
    w_s = generate_ace(params, n * 2.0 / 86400, 11 + regd.index[0].toordinal())
    sim = simulate(build_controller(cfg, "pjm"), w_s, Plant.from_config(cfg),
                   PlantState.from_config(cfg))
    out = real_ace(regd, cfg, params, 11)
    # w = w_s + Pe_s − Pe_real while the BES can follow both (Pe[k] = RegD[k−1])
    pe_real = np.r_[0.0, cfg.bes.power_mw * regd.to_numpy()[:-1]]
    ok = ~out["bes_limited"].to_numpy()
    expected = w_s + sim["pe"] - pe_real
    assert ok.mean() > 0.99
    np.testing.assert_allclose(out["ace_mw"].to_numpy()[ok], expected[ok], atol=1e-6)


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    real_pjm_dir()
    mp = pytest.MonkeyPatch()
    folder = tmp_path_factory.mktemp("cache")
    mp.setenv("AGCCTL_CACHE", str(folder))
    yield folder
    mp.undo()


@pytest.fixture(scope="module")
def splits(cache):
    return real_data_splits()


@pytest.mark.real_data
def test_real_data_splits(splits):
    assert list(splits) == ["train", "test_2016", "test_2020"]
    days = {k: [str(d.date()) for d in v.index.normalize().unique()] for k, v in splits.items()}
    assert days["train"] == [f"2016-03-0{d}" for d in range(1, 6)]
    assert days["test_2016"] == ["2016-03-06", "2016-03-07"]
    assert days["test_2020"] == ["2020-07-16", "2020-07-17", "2020-07-22"]
    for frame in splits.values():
        assert list(frame.columns) == ["ace_mw"]
        assert len(frame) == 43_200 * frame.index.normalize().nunique()
        x = frame["ace_mw"].to_numpy()
        assert np.all(np.isfinite(x)) and 100.0 < x.std() < 600.0


@pytest.mark.real_data
def test_real_data_splits_are_read_from_the_cache(splits, cache, monkeypatch):
    assert len(list((cache / "real").glob("*.parquet"))) == 2  # one per real file

    def not_again(*args, **kwargs):
        raise AssertionError("rebuilt although cached")

    monkeypatch.setattr("agcctl.data.real_ace.real_ace", not_again)
    again = real_data_splits()
    for name, frame in splits.items():
        assert frame.index.equals(again[name].index)
        np.testing.assert_array_equal(frame.to_numpy(), again[name].to_numpy())


@pytest.mark.real_data
def test_real_ace_command_writes_a_contiguous_training_file(cache, tmp_path, capsys):
    out = tmp_path / "train.parquet"
    assert main(["data", "real-ace", "--split", "train", "--out", str(out)]) == 0
    data = read_signals(out)
    assert len(data.segments()) == 1 and len(data.frame) == 5 * 43_200
    assert "test_2020" in capsys.readouterr().out


def test_missing_real_folder_is_one_line_error(tmp_path, capsys):
    code = main(["data", "real-ace", "--pjm-dir", str(tmp_path / "nowhere"),
                 "--out", str(tmp_path / "x.parquet")])
    err = capsys.readouterr().err
    assert code == 2 and "real PJM data file missing" in err and err.count("\n") == 1
