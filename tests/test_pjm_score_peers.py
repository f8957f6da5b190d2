"""agcctl's PJM score against two public scorers, rule by rule (docs/metrics.md, "Rules").

The peers are independent ports (``tests/peer_scores.py``) of GMLC-1-4-2/battery_interface's
``perf_score`` and of the University of Michigan's ``pjmScoringPassFailv5.m``. Every case
is one hour of 10-s samples (391, what GMLC reads), normalized and aligned as agcctl
aligns them. Each documented difference has a case that shows it; on the cases where no
documented rule applies agcctl (``shift_rule="max_correlation"``) must equal GMLC to
rounding, so a difference nobody documented fails here.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from peer_scores import gmlc_hour, gmlc_record, umich_score

from agcctl.pjm_score import performance_score

HOUR = 391
"""10-s samples GMLC reads for an hour (65 minutes and one sample)."""


def agcctl(s10, r10, **kwargs):
    """agcctl's score of signal ``s10`` and response ``r10`` (10-s samples, C_d = 1)."""
    regd = np.append(np.asarray(s10, float), 0.0)  # the last command has no response
    pe = np.insert(np.asarray(r10, float), 0, 0.0)  # pe[k + 1] answers regd[k]
    return performance_score(regd, pe, 1.0, dt_s=10.0, sample_s=10.0, **kwargs)


def plain_case(seed: int, lag: int = 2, noise: float = 0.02):
    """A RegD-like signal (every window's std well above 0.01) and a late, noisy response."""
    rng = np.random.default_rng(seed)
    k = np.arange(HOUR + lag)
    signal = 0.4 * np.sin(2 * np.pi * k / 47.0) + 0.1 * np.cumsum(rng.normal(0, 0.05, k.size))
    response = signal[:HOUR] + noise * rng.normal(size=HOUR)
    return signal[lag:], response  # the response trails the signal by ``lag`` samples


def parts(score):
    return np.array([score.score, score.accuracy, score.delay, score.precision])


# ------------------------------------------------------------------ agreement with GMLC
@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("lag", [0, 1, 3, 7])
def test_without_a_documented_rule_in_play_agcctl_equals_gmlc(seed, lag):
    s10, r10 = plain_case(seed, lag)
    ours = agcctl(s10, r10, shift_rule="max_correlation")
    assert ours.n_windows == 12 and not ours.window_slope_rule.any()
    np.testing.assert_allclose(parts(ours), parts(gmlc_hour(s10, r10)), rtol=0, atol=1e-12)


# ------------------------------------------------------- rule G1: the shift that is chosen
def test_g1_agcctl_takes_the_coincident_shift_where_gmlc_takes_the_highest_correlation():
    # clipped and noisy: the highest correlation sits at a late shift, the coincident
    # correlation + delay score at an early one
    s10, r10 = plain_case(3, lag=1, noise=0.15)
    r10 = np.clip(r10, -0.25, 0.25)
    ours, peer = agcctl(s10, r10), gmlc_hour(s10, r10)
    same_rule = agcctl(s10, r10, shift_rule="max_correlation")
    np.testing.assert_allclose(parts(same_rule), parts(peer), atol=1e-12)
    assert ours.delay > peer.delay and ours.score > peer.score


# ------------------------------------------------------------ rule G2: the low-variance rule
def quiet_first_window():
    """Plain case whose first window is a slow ramp (std < 0.01) answered 5 samples late."""
    s10, r10 = plain_case(1, lag=0, noise=0.0)
    ramp = 0.001 * np.arange(30)
    s10, r10 = s10.copy(), r10.copy()
    s10[:30] = ramp
    r10[:35] = np.concatenate([np.zeros(5), ramp]) * 3.0  # steeper, 5 samples late
    return s10, r10


def test_g2_gmlc_scores_a_quiet_window_by_its_unshifted_slope_with_delay_one():
    s10, r10 = quiet_first_window()
    ours = agcctl(s10, r10, shift_rule="max_correlation")
    peer = gmlc_hour(s10, r10)
    assert ours.window_slope_rule[0] and ours.window_slope_rule.sum() == 1
    # the other 11 windows agree; the first differs only by the slope rule's shifts
    rest_delay = (peer.delay * 12 - 1.0) / 11
    np.testing.assert_allclose(ours.window_delay[1:].mean(), rest_delay, atol=1e-12)
    assert ours.window_shift_s[0] > 0  # agcctl tries every shift; GMLC shift 0, delay 1
    assert peer.delay * 12 - ours.window_delay[1:].sum() == pytest.approx(1.0)


# ------------------------------------------------------ rule G3: negative correlations
def test_g3_gmlc_keeps_a_negative_correlation_agcctl_clips_it_to_zero():
    s10 = 0.002 * (np.arange(HOUR) - HOUR // 2)  # a ramp: every window's std is 0.017
    r10 = -s10  # a unit that answers the wrong way: correlation -1 at every shift
    ours = agcctl(s10, r10, shift_rule="max_correlation")
    peer = gmlc_hour(s10, r10)
    assert peer.accuracy < -0.99 and ours.accuracy == 0.0


# ------------------------------------------------- rule G4: what counts as a flat response
def test_g4_a_response_with_std_below_1e5_is_flat_for_gmlc_not_for_agcctl():
    s10, _ = plain_case(4, lag=0)
    rng = np.random.default_rng(4)
    r10 = 0.3 + 1e-6 * rng.normal(size=HOUR)  # std 1e-6: flat to GMLC, moving to agcctl
    ours = agcctl(s10, r10, shift_rule="max_correlation")
    peer = gmlc_hour(s10, r10)
    assert peer.accuracy == 0.0 and peer.delay == 0.0  # all-zero correlations: last shift
    assert ours.accuracy > 0.0  # the largest of 31 correlations with noise


def test_g4_an_exactly_flat_response_gets_delay_one_here_and_zero_in_gmlc():
    s10, _ = plain_case(5, lag=0)
    r10 = np.full(HOUR, 0.2)
    ours = agcctl(s10, r10, shift_rule="max_correlation")
    peer = gmlc_hour(s10, r10)
    assert ours.accuracy == peer.accuracy == 0.0
    assert ours.delay == 1.0 and peer.delay == 0.0
    np.testing.assert_allclose(ours.precision, peer.precision, atol=1e-12)


# --------------------------------------------------------------- rule G5: an idle signal
def test_g5_an_idle_signal_followed_exactly_has_precision_one_here_zero_in_gmlc():
    s10, r10 = plain_case(6, lag=0, noise=0.0)
    s10, r10 = s10.copy(), r10.copy()
    s10[:30] = 0.0  # RegD 0 for five minutes, and the unit stays at 0
    r10[:30] = 0.0
    ours = agcctl(s10, r10, shift_rule="max_correlation")
    peer = gmlc_hour(s10, r10)
    assert ours.window_precision[0] == 1.0
    assert ours.precision - peer.precision == pytest.approx(1.0 / 12, abs=1e-12)


# ----------------------------------------------------------------- rule G6: the hour loop
@pytest.mark.parametrize("minutes, gmlc_hours", [(64, 0), (65, 0), (66, 1), (125, 1),
                                                 (126, 2)])
def test_g6_gmlc_scores_only_hours_that_end_65_minutes_before_the_record(minutes,
                                                                           gmlc_hours):
    n = minutes * 30 + 1  # 2-s samples of the whole record
    rng = np.random.default_rng(minutes)
    s2 = np.sin(np.arange(n) / 40.0) * 0.4 + 0.01 * rng.normal(size=n)
    assert len(gmlc_record(s2, s2)) == gmlc_hours
    regd = np.append(s2, 0.0)
    pe = np.insert(s2, 0, 0.0)
    ours = performance_score(regd, pe, 1.0)
    assert ours.n_windows == (n // 5 + 1 - 30) // 30  # every whole window that fits
    assert ours.n_windows > 0


# ------------------------------------------------------- the UMich scorer: its own rules
def test_u1_umich_penalizes_no_delay_and_allows_ten_seconds_in_precision():
    s10, _ = plain_case(7, lag=0)
    exact = umich_score(s10, s10)  # a perfect, instant follower
    assert exact.accuracy == pytest.approx(1.0)
    assert exact.delay == pytest.approx(29 / 30, abs=0.02)  # δ = 0 scores 29/30, not 1
    assert exact.precision < 1.0  # precision compares r[t+1] with s[t]
    ours = agcctl(s10, s10)
    assert (ours.accuracy, ours.delay, ours.precision) == (1.0, 1.0, 1.0)
    late = np.concatenate([[s10[0]], s10[:-1]])  # ten seconds late
    umich_late = umich_score(s10, late)
    assert umich_late.precision > exact.precision  # the allowance rewards being late
    assert agcctl(s10, late).precision < 1.0


def test_u2_umich_normalizes_precision_by_the_records_signed_mean():
    s10, r10 = plain_case(8, lag=0, noise=0.05)
    centred = s10 - s10.mean() + 1e-3  # a mean near zero: UMich's error blows up
    peer = umich_score(centred, r10 - s10.mean() + 1e-3)
    ours = agcctl(centred, r10 - s10.mean() + 1e-3)
    assert peer.precision < 0.05 and peer.score < -10  # pjmScore is not clipped
    assert ours.precision > 0.5


def test_u3_umich_has_no_low_variance_rule_and_rolls_its_windows():
    s10, r10 = quiet_first_window()
    ours = agcctl(s10, r10)
    peer = umich_score(s10, r10)
    assert ours.window_slope_rule[0]
    assert np.isfinite(peer.score)  # scored by correlation in every rolling window


# ------------------------------------------------------- the effect table in docs/metrics.md
def day_scores(law: str) -> tuple[float, float, float, int, float]:
    """Hour-mean composites of the first test day at 200 MW / 15 min, by every scorer."""
    from agcctl import Plant, build_controller, load_config
    from agcctl.data.ace import load_ace
    from agcctl.model.loop import PlantState
    from agcctl.sim.simulate import simulate

    cfg = load_config("size-200mw-15min")
    w = np.asarray(load_ace(None).values)[:43_201]
    run = simulate(build_controller(cfg, law), w, Plant.from_config(cfg),
                   PlantState.from_config(cfg))
    s10 = (run["regd"][:-1] / cfg.bes.power_mw)[::5]
    r10 = (run["pe"][1:] / cfg.bes.power_mw)[::5]
    hours = [(s10[a:a + HOUR], r10[a:a + HOUR]) for a in range(0, 23 * 360, 360)]
    ours = np.mean([agcctl(s, r).score for s, r in hours])
    max_corr = np.mean([agcctl(s, r, shift_rule="max_correlation").score for s, r in hours])
    peer = np.mean([gmlc_hour(s, r).score for s, r in hours])
    umich = np.array([umich_score(s[:361], r[:361]).score for s, r in hours])
    return ours, max_corr, peer, int(np.isnan(umich).sum()), float(np.nanmean(umich))


def documented_effects() -> dict[str, list[str]]:
    from pathlib import Path

    text = (Path(__file__).parents[1] / "docs" / "metrics.md").read_text()
    rows = {}
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if cells[0] in ("PJM", "Proposed (lookup)") and len(cells) == 5:
            rows[cells[0]] = cells[1:]
    return rows


@pytest.mark.slow
@pytest.mark.parametrize("law, row", [("pjm", "PJM"), ("lookup", "Proposed (lookup)")])
def test_effect_of_the_rules_on_a_day(law, row):
    ours, max_corr, peer, nan_hours, umich = day_scores(law)
    cells = documented_effects()[row]
    for value, cell in zip((ours, max_corr, peer), cells):
        assert float(cell) == pytest.approx(value, abs=5e-5), (row, cells)
    assert cells[3].startswith(f"NaN in {nan_hours} of 23 hours")
    rest = re.search(r"; (−?[0-9.]+) over the rest", cells[3])
    assert rest and float(rest.group(1).replace("−", "-")) == pytest.approx(umich, abs=5e-3)
