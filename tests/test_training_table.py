"""Table fitting, the versioned table file, training determinism and the w_e tuning rule."""

import dataclasses
import json

import numpy as np
import pytest
from conftest import synthetic_w

from agcctl.config import load_config
from agcctl.controllers import build_controller
from agcctl.controllers.lookup import load_table, lookup_params
from agcctl.errors import ConfigError, TrainingError
from agcctl.fsoc_file import read_table_file
from agcctl.parallel import LocalExecutor, progress_enabled
from agcctl.training import train as train_module
from agcctl.training.fit import fit_table
from agcctl.training.train import train, train_weights
from agcctl.training.tuning import check_grid, knee_distance, pareto_mask, tune_soc_weight


@pytest.fixture(scope="module")
def cfg():
    return load_config("size-200mw-15min")


@pytest.fixture(scope="module")
def w():
    return synthetic_w(6_000, seed=5)


@pytest.fixture(scope="module")
def trained(cfg, w):
    return train(cfg, w, stride=7, executor=LocalExecutor(1))


def test_fit_is_the_bin_mean_with_interpolated_thin_bins(cfg):
    law = lookup_params(cfg)  # 500 bins over E = 50 MWh: 0.1 MWh per bin
    width = cfg.bes.energy_mwh / cfg.lookup.bins
    soc = np.array([10.5, 10.5, 10.5, 30.5, 30.5, 30.5, 20.5]) * width
    gains = np.array([1.0, 2.0, 3.0, 10.0, 20.0, 30.0, 99.0])
    fit = fit_table(soc, gains, law, min_windows=3)
    assert fit.counts[10] == 3 and fit.counts[30] == 3 and fit.counts[20] == 1
    assert fit.raw_mean[10] == 2.0 and fit.raw_mean[30] == 20.0 and fit.raw_mean[20] == 99.0
    assert np.isnan(fit.raw_mean[0])
    # bin 20 is thin: linear between bins 10 and 30; constant beyond the outer bins
    assert fit.f_soc[20] == pytest.approx(11.0)
    assert fit.f_soc[0] == 2.0 and fit.f_soc[499] == 20.0
    assert fit.thin.sum() == cfg.lookup.bins - 2


def test_fit_without_any_full_bin_is_an_error(cfg):
    with pytest.raises(TrainingError, match="min_bin_windows"):
        fit_table(np.array([1.0, 2.0]), np.array([3.0, 4.0]), lookup_params(cfg), 5)


def test_training_split_shorter_than_a_window_is_an_error(cfg):
    with pytest.raises(TrainingError, match="shorter than one window"):
        train(cfg, np.zeros(cfg.training.window_ticks), executor=LocalExecutor(1))


def test_trained_table_is_a_valid_lookup_table(cfg, trained):
    assert trained.f_soc.shape == (cfg.lookup.bins,)
    assert np.all(trained.f_soc >= 0) and np.all(trained.f_soc <= cfg.training.gain_max)
    assert trained.metadata["windows"] == trained.t0.size == len(range(0, 6_000 - 450, 7))
    ctrl = build_controller(cfg, "lookup", trained.f_soc)
    assert ctrl.table.shape == (cfg.lookup.bins,)


def test_training_is_bit_identical_for_any_worker_count_and_chunking(cfg, w, trained,
                                                                      monkeypatch):
    two = train(cfg, w, stride=7, executor=LocalExecutor(2))
    np.testing.assert_array_equal(two.gains, trained.gains)
    np.testing.assert_array_equal(two.f_soc, trained.f_soc)
    monkeypatch.setattr(train_module, "CHUNK_WINDOWS", 37)
    small = train(cfg, w, stride=7, executor=LocalExecutor(2))
    np.testing.assert_array_equal(small.gains, trained.gains)
    np.testing.assert_array_equal(small.f_soc, trained.f_soc)


def test_tables_trained_together_are_the_tables_trained_alone(cfg, w, trained):
    together = train_weights(cfg, w, soc_weights=[10.0, None], stride=7,
                             executor=LocalExecutor(2))
    alone = train(cfg, w, soc_weight=10.0, stride=7, executor=LocalExecutor(1))
    for a, b in ((together[0], alone), (together[1], trained)):
        np.testing.assert_array_equal(a.gains, b.gains)
        np.testing.assert_array_equal(a.costs, b.costs)
        np.testing.assert_array_equal(a.f_soc, b.f_soc)
        assert a.metadata["soc_weight"] == b.metadata["soc_weight"]
        assert a.metadata["training"] == b.metadata["training"]
    assert not np.array_equal(together[0].f_soc, together[1].f_soc)


def test_table_file_round_trip_and_provenance(cfg, trained, tmp_path):
    path = tmp_path / "t.npz"
    trained.save(path)
    stored = read_table_file(path)
    np.testing.assert_array_equal(stored.f_soc, trained.f_soc)
    np.testing.assert_array_equal(stored.counts, trained.fitted.counts)
    meta = stored.metadata
    assert meta["format_version"] == 1 and meta["soc_weight"] == cfg.training.soc_weight
    assert meta["window_ticks"] == 450 and meta["compatibility"]["bes.duration_min"] == 15.0
    assert len(meta["data"]["fingerprint"]) == 20 and meta["code"]["source"]
    np.testing.assert_array_equal(load_table(path, cfg.lookup.bins, cfg), trained.f_soc)
    with_table = dataclasses.replace(cfg, lookup=dataclasses.replace(cfg.lookup,
                                                                     fsoc_file=str(path)))
    np.testing.assert_array_equal(build_controller(with_table, "lookup").table, trained.f_soc)


def test_table_from_another_config_is_refused(cfg, trained, tmp_path):
    path = tmp_path / "t.npz"
    trained.save(path)
    other = load_config("size-200mw-60min")
    with pytest.raises(ConfigError, match=r"bes\.duration_min = 15\.0 but the config"):
        load_table(path, other.lookup.bins, other)
    changed = dataclasses.replace(cfg, lookup=dataclasses.replace(cfg.lookup, kp=0.5))
    with pytest.raises(ConfigError, match=r"lookup\.kp"):
        load_table(path, cfg.lookup.bins, changed)


@pytest.mark.parametrize("damage", ["truncate", "garbage", "metadata"])
def test_corrupted_table_file_is_refused(cfg, trained, tmp_path, damage):
    path = tmp_path / "t.npz"
    trained.save(path)
    if damage == "truncate":
        path.write_bytes(path.read_bytes()[:300])
    elif damage == "garbage":
        path.write_bytes(b"not a zip file at all")
    else:
        np.savez(path, f_soc=trained.f_soc, metadata=np.array("{not json"))
    with pytest.raises(ConfigError, match="t.npz") as info:
        load_table(path, cfg.lookup.bins, cfg)
    assert "\n" not in str(info.value)


def test_plain_npz_and_csv_tables_still_load(cfg, tmp_path):
    np.savez(tmp_path / "plain.npz", f_soc=np.full(500, 3.0))
    assert load_table(tmp_path / "plain.npz", 500, cfg)[0] == 3.0
    np.savetxt(tmp_path / "t.csv", np.full(500, 4.0), delimiter=",")
    assert load_table(tmp_path / "t.csv", 500, cfg)[-1] == 4.0


@pytest.mark.parametrize("grid", [[], [1.0, -2.0], [float("nan")], [float("inf")]])
def test_bad_weight_grid_is_refused(grid):
    with pytest.raises(ConfigError, match="w_e"):
        check_grid(grid)


def test_bad_weight_grid_in_a_config_file_is_refused(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("[bes]\npower_mw = 200.0\nduration_min = 15.0\n"
                    "[training]\nsoc_weight_grid = []\n")
    with pytest.raises(ConfigError, match="soc_weight_grid"):
        load_config(path)


def test_pareto_and_knee_rule():
    points = np.array([[10.0, 100.0], [11.0, 50.0], [12.0, 60.0], [15.0, 20.0],
                       [30.0, 10.0]])
    mask = pareto_mask(points[:, 0], points[:, 1])
    assert mask.tolist() == [True, True, False, True, True]
    distance = knee_distance(points, mask)
    assert np.isnan(distance[2])
    # scaled over the front: ace2 10..30, e2 10..100; (15, 20) is nearest the utopia (10, 10)
    assert int(np.nanargmin(distance)) == 3
    assert distance[3] == pytest.approx(np.hypot(5 / 20, 10 / 90))


def test_tuning_chooses_the_knee_of_its_own_grid(cfg):
    w = synthetic_w(4_000, seed=6)
    cfg = dataclasses.replace(cfg, training=dataclasses.replace(cfg.training, min_bin_windows=1))
    result = tune_soc_weight(cfg, w, grid=[100.0, 1.0, 10.0], stride=25,
                             executor=LocalExecutor(1))
    weights = [p.soc_weight for p in result.points]
    assert weights == [1.0, 10.0, 100.0]
    chosen = next(p for p in result.points if p.soc_weight == result.chosen)
    assert chosen.pareto
    assert chosen.score == min(p.score for p in result.points if p.pareto)
    assert set(result.references) == {"pjm", "lqr"}
    assert json.loads(json.dumps(result.to_dict()))["chosen"] == result.chosen


def test_progress_bars_are_off_without_a_terminal():
    assert progress_enabled(False) is False
    assert progress_enabled(True) is False  # pytest captures stderr: not a TTY
