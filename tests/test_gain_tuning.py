"""The gains designed for the 2-s loop: the stability bound, the refusals, the round trip."""

import json

import numpy as np
import pytest
from conftest import synthetic_w

from agcctl.config import load_config
from agcctl.controllers.lookup import with_lookup_gains
from agcctl.errors import TrainingError
from agcctl.training.design import loop_radii
from agcctl.training.gains import GainTuning, tune_gains


@pytest.fixture(scope="module")
def search():
    cfg = load_config("size-400mw-15min")
    w = synthetic_w(60_000, seed=4)
    return cfg, w, tune_gains(cfg, w, kp_grid=[0.5, 1.0], ki_grid=[0.8], soc_weights=[10, 100],
                              stride=8, max_fast_radius=0.9)


def test_the_paper_gain_is_refused_untrained_and_the_choice_is_stable(search):
    cfg, _, result = search
    by_kp = {kp: [p for p in result.points if p.kp == kp] for kp in (0.5, 1.0)}
    assert all(not p.trained and not p.stable and p.fast_radius > 0.9 for p in by_kp[1.0])
    assert all(p.trained and p.stable for p in by_kp[0.5])
    assert result.trainings == 2 and result.kp == 0.5 and result.soc_weight in (10.0, 100.0)
    chosen = next(p for p in result.points if (p.kp, p.soc_weight) == (0.5, result.soc_weight))
    table_radius = loop_radii(with_lookup_gains(cfg, 0.5, 0.8), "lookup",
                              np.full(cfg.lookup.bins, 5.0))
    assert chosen.fast_radius == pytest.approx(table_radius[1], abs=0.05)  # K^D_p sets it


def test_the_search_survives_its_json_form(search):
    result = search[2]
    again = GainTuning.from_dict(json.loads(json.dumps(result.to_dict())))
    assert json.dumps(again.to_dict()) == json.dumps(result.to_dict())  # NaN: not ==


def test_no_stable_candidate_is_an_error_naming_the_grid(search):
    cfg, w, _ = search
    with pytest.raises(TrainingError, match=r"no stable gains: lookup\.kp in \[1\.0, 2\.0\], "
                       r"lookup\.ki_per_min in \[0\.8\], w_e in \[10\.0\]"):
        tune_gains(cfg, w, kp_grid=[1.0, 2.0], ki_grid=[0.8], soc_weights=[10],
                   stride=8, max_fast_radius=0.9)
