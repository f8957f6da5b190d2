"""Configuration: the TOML schema, its defaults and its validation.

Every model and controller parameter is a named field of one of the section dataclasses
below. ``configs/defaults.toml`` lists the same defaults (a test keeps the two equal);
a size file such as ``configs/size-200mw-15min.toml`` only sets what differs.

Values are validated when a file is loaded; an unknown section or key, a value of the wrong
type or one outside its range raises :class:`~agcctl.errors.ConfigError` with a one-line
message naming the file, the key and the value.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from agcctl.errors import ConfigError, OptionError
from agcctl.resources import configs_dir
from agcctl.timebase import STEP_S, check_day_ticks

__all__ = ["AgcConfig", "BesConfig", "CONFIG_DIR", "COUNT_MAX", "CanConfig", "Config",
           "DAYS", "DAYS_MAX", "DEFAULT_SIZE", "EFFICIENCY_RANGE",
           "EmulatorConfig", "FRACTION_RANGE", "GAIN", "GAIN_MAX", "GAIN_SOURCES",
           "GeneratorConfig", "INITIAL_SOC_MODES", "LAW_SECTIONS", "LQR_WEIGHT",
           "LookupConfig", "LqrConfig", "MpcConfig", "POWER", "POWER_MAX_MW",
           "PRESET_GAIN_ENTRY", "PjmConfig", "RENAMED_KEYS", "REQUIRED_KEYS", "Range",
           "RuntimeConfig", "SECTIONS", "SIZE_NAMES",
           "SOC_WEIGHT", "SOC_WEIGHT_MAX", "SOC_WEIGHT_SOURCES", "SOLVER_PASSES", "SPEED",
           "SPLITS", "STEP_MAX", "STRIDE", "SimulationConfig", "TICK", "TICKS", "TICKS_MAX",
           "TIMEOUT", "TIME_CONSTANT", "TrainingConfig", "check_value", "config_field",
           "config_from_dict", "config_to_dict", "declare_law_section", "describe_fields",
           "field_range", "field_value", "load_config", "option_type", "read_toml",
           "resolve_config_path", "say_deprecated"]

CONFIG_DIR = configs_dir()
"""The shipped ``configs/`` folder (:mod:`agcctl.resources`)."""

DEFAULT_SIZE = "size-200mw-15min"
"""Storage size used when no ``--config`` is given (the first row of the paper's table)."""

SIZE_NAMES = (
    "size-200mw-15min",
    "size-200mw-20min",
    "size-200mw-30min",
    "size-200mw-60min",
    "size-300mw-15min",
    "size-400mw-15min",
)
"""The six storage sizes of the paper's Table I, as config names under ``configs/``."""


def _show_number(value: float, integer: bool = False) -> str:
    """A bound as messages and docs write it: ``1e6``, ``0.001``, ``100000``."""
    if integer:
        return str(int(value))
    text = f"{value:g}"
    return text.replace("e+0", "e").replace("e+", "e").replace("e-0", "e-")


@dataclass(frozen=True)
class Range:
    """The values a numeric config key or command-line option accepts: finite, in bounds.

    Every numeric config field carries one (its ``range`` metadata); the command-line
    options take theirs from the field they override or from the shared ranges below
    (:func:`option_type`), so a value is checked the same way wherever it comes from.

    Attributes:
        low: Lower bound.
        high: Upper bound (inclusive).
        integer: Only integers are accepted.
        low_open: The lower bound itself is excluded.
        text: What the messages say is expected; empty means it is derived from the bounds.
    """

    low: float
    high: float
    integer: bool = False
    low_open: bool = False
    text: str = ""

    def contains(self, value: Any) -> bool:
        """Whether ``value`` is a finite number (an integer if required) within the bounds."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return False
        if self.integer and not isinstance(value, int):
            return False
        if isinstance(value, float) and not math.isfinite(value):
            return False
        above = value > self.low if self.low_open else value >= self.low
        return above and value <= self.high

    @property
    def expected(self) -> str:
        """The accepted values in words, e.g. ``a positive number up to 1e6``."""
        if self.text:
            return self.text
        kind = "integer" if self.integer else "number"
        article = "an" if self.integer else "a"
        low = _show_number(self.low, self.integer)
        high = _show_number(self.high, self.integer)
        if self.high >= 1000 and self.low >= 0:
            if self.low == 0 and self.low_open:
                return f"a positive {kind} up to {high}"
            if self.low == 1 and self.integer:
                return f"a positive integer up to {high}"
            return f"{article} {kind} >= {low} up to {high}" if not self.low_open else (
                f"{article} {kind} > {low} up to {high}")
        return f"{article} {kind} in {'(' if self.low_open else '['}{low}, {high}]"

    def check(self, value: Any) -> bool:
        """Alias of :meth:`contains`, the ``check`` of a config field."""
        return self.contains(value)


POWER_MAX_MW = 1e6
"""Largest power rating or capacity (MW): 1 TW, beyond any power system."""

POWER = Range(1e-3, POWER_MAX_MW, text="a positive number from 0.001 (1 kW) up to 1e6 MW")
"""Power ratings and capacities (MW): from 1 kW up to :data:`POWER_MAX_MW`."""

TIME_CONSTANT = Range(1e-3, 1e6, text="a positive number from 0.001 up to 1e6 s")
"""Time constants and durations of the model (s): 1 ms to 1e6 s (11.6 days)."""

RESPONSE_TIME = Range(0, 86400, text="a number of seconds from 0 (none) up to 86400 (one day)")
"""A dynamic response of the loop (the ACE filter, the BES lag): 0 is none."""

TIMEOUT = Range(0, 1e6, low_open=True)
"""Timeouts, periods and budgets of the runtime and the solvers (s): up to 1e6 s."""

GAIN_MAX = 1e6
"""Largest controller gain of any unit."""

GAIN = Range(0, GAIN_MAX)
"""Controller gains (K_p, K_i, f_SoC, K_e, K_I): 0 up to :data:`GAIN_MAX`."""

SOC_WEIGHT_MAX = 1e12
"""Largest SoC weight w_e (MW²/MWh²); the paper's values lie in 1 … 1000."""

SOC_WEIGHT = Range(0, SOC_WEIGHT_MAX)
"""w_e of the window cost and the MPC objective."""

LQR_WEIGHT = Range(-1e12, 1e12, text="a number in [-1e12, 1e12] (negative: the paper's default)")
"""A diagonal entry of the LQR design's Q (negative selects the paper's value)."""

FRACTION_RANGE = Range(0, 1)
EFFICIENCY_RANGE = Range(0, 1, low_open=True)

TICKS_MAX = 100_000
"""Longest window or horizon (ticks): 100000 ticks = 2.3 days at 2 s."""

TICKS = Range(1, TICKS_MAX, integer=True)
"""Window lengths and horizons (ticks)."""

STEP_MAX = 1_000_000_000
"""Largest stride or replan interval (ticks), and largest count of windows or iterations."""

STRIDE = Range(1, STEP_MAX, integer=True)
"""Strides and replan intervals (ticks)."""

COUNT_MAX = 1_000_000
"""Largest number of bins or search points."""

DAYS_MAX = 10_000.0
"""Most days a command reads or replays (27 years; a pandas time span holds 106751 days)."""

DAYS = Range(0, DAYS_MAX, low_open=True)
"""Day counts of the command line and the config (``--train-days``, ``mpc.table_days``)."""

SPLITS = ("train", "test", "all")
"""Parts of a dataset a run can use: the first ``train_days`` days, the rest, or all."""

TICK = Range(float(STEP_S), float(STEP_S), text=f"{float(STEP_S)}, the time step of the ACE data "
             "(every data file and the synthetic default are sampled every 2 s; "
             "docs/data-formats.md)")
"""``simulation.dt_s``: the tick must be the step of the data the loop runs on."""

def config_field(default: Any, unit: str, doc: str, check: Any = None, expected: str = "") -> Any:
    """Declare a config field with its unit, meaning and accepted values.

    The one schema machinery of the package's TOML files: the config's sections here, the
    synthetic-ACE parameters (:mod:`agcctl.data.synthetic`) too; a value read from a file
    is checked against its field by :func:`field_value`.

    Args:
        default: The default value.
        unit: Unit of the value ("" for none).
        doc: Meaning, one line.
        check: A :class:`Range` for a number, or a predicate (then ``expected`` says what
            it accepts); None accepts any value of the default's type.
        expected: What ``check`` accepts, in words (derived from a :class:`Range`).
    """
    if isinstance(check, Range):
        meta = {"range": check, "check": check.check, "expected": check.expected}
    else:
        meta = {"range": None, "check": check, "expected": expected}
    return field(default=default, metadata={"unit": unit, "doc": doc, **meta})


@dataclass(frozen=True)
class SimulationConfig:
    """Time base of the discrete model."""

    dt_s: float = config_field(2.0, "s", "tick length Δ (the step of the ACE data)", TICK)


@dataclass(frozen=True)
class GeneratorConfig:
    """Conventional generator fleet that follows RegA (docs/model.md, 'Generator fleet')."""

    capacity_mw: float = config_field(400.0, "MW", "RegA capacity C_a", POWER)
    deadband_fraction: float = config_field(
        0.005, "1", "command deadband db as a share of C_a", FRACTION_RANGE
    )
    governor_time_constant_s: float = config_field(30.0, "s", "governor lag T_g", TIME_CONSTANT)
    full_ramp_time_s: float = config_field(
        300.0, "s", "time to ramp through C_a; ramp limit r = C_a / this", TIME_CONSTANT
    )
    initial_mw: float = config_field(0.0, "MW", "initial output Pg[0] and setpoint s[-1]",
                               Range(-POWER_MAX_MW, POWER_MAX_MW))


@dataclass(frozen=True)
class BesConfig:
    """Battery energy storage that follows RegD (docs/model.md, 'BES')."""

    power_mw: float = config_field(200.0, "MW", "power rating C_d", POWER)
    duration_min: float = config_field(
        15.0, "min", "energy E = C_d × duration", Range(
            1e-3, 1e6, text="a positive number from 0.001 up to 1e6 min")
    )
    soc_min_fraction: float = config_field(0.0, "1", "lower SoC bound S_min / E", FRACTION_RANGE)
    soc_max_fraction: float = config_field(1.0, "1", "upper SoC bound S_max / E", FRACTION_RANGE)
    initial_soc_fraction: float = config_field(0.5, "1", "initial SoC S[0] / E", FRACTION_RANGE)
    charge_efficiency: float = config_field(
        math.sqrt(0.85), "1", "one-way charge efficiency η_c (85 % round trip)",
        EFFICIENCY_RANGE,
    )
    discharge_efficiency: float = config_field(
        math.sqrt(0.85), "1", "one-way discharge efficiency η_d", EFFICIENCY_RANGE
    )
    response_time_constant_s: float = config_field(
        0.0, "s", "first-order lag T_b of the delivered power behind RegD (0: none)",
        RESPONSE_TIME,
    )

    @property
    def energy_mwh(self) -> float:
        """Energy capacity E in MWh."""
        return self.power_mw * self.duration_min / 60.0


@dataclass(frozen=True)
class AgcConfig:
    """The RegA path shared by every controller and the anti-windup integrator."""

    kp: float = config_field(0.0, "1", "proportional gain K_p of the RegA PI law", GAIN)
    ki_per_min: float = config_field(
        0.4, "1/min", "integral gain K_i of the RegA PI law (I in MW·min)", GAIN
    )
    integral_time_s: float = config_field(60.0, "s", "integrator time unit τ_I", TIME_CONSTANT)
    rega_time_constant_s: float = config_field(
        150.0, "s", "RegA low-pass time constant T_a", TIME_CONSTANT
    )
    ace_filter_time_constant_s: float = config_field(
        0.0, "s", "first-order ACE measurement filter T_f that every controller sees (0: none)",
        RESPONSE_TIME,
    )


@dataclass(frozen=True)
class PjmConfig:
    """PJM conditional-neutrality RegD law (paper §II-C)."""

    regd_time_constant_s: float = config_field(
        10.0, "s", "RegD low-pass time constant T_d", TIME_CONSTANT
    )
    neutrality_horizon_s: float = config_field(
        1800.0, "s", "time constant of the neutrality feedback on RegD's energy", TIME_CONSTANT
    )
    conditional: bool = config_field(
        True, "", "apply neutrality only while RegA is unsaturated (post-2017 rule)"
    )
    rega_saturation_fraction: float = config_field(
        0.95, "1", "|RegA| / C_a at or above which RegA counts as saturated", FRACTION_RANGE
    )


GAIN_SOURCES = ("preset", "lqr", "dlqr", "sampled", "loop")


def _gain_source(value: str) -> bool:
    return value in GAIN_SOURCES


PRESET_GAIN_ENTRY = Range(-GAIN_MAX, GAIN_MAX)
"""Each entry of ``lqr.preset_gain``."""


def _four_numbers(value: list) -> bool:
    return len(value) == 4 and all(PRESET_GAIN_ENTRY.contains(v) for v in value)


@dataclass(frozen=True)
class LqrConfig:
    """LQR RegD law (paper §II-D) and the model it is designed on."""

    gain_source: str = config_field(
        "preset", "", "preset (paper's K), lqr (control.lqr), dlqr (ZOH + control.dlqr), "
        "sampled (ZOH + the one-tick BES delay + control.dlqr) or loop (control.dlqr on the "
        "simulator's 2-s loop)",
        _gain_source, "one of " + ", ".join(GAIN_SOURCES),
    )
    preset_gain: tuple = config_field(
        (0.4309, -0.0339, 0.1210, -8.0), "1, 1, 1, MW/MWh",
        "K on x = [P_ace, RegA, K_i·I, e] (paper's K; e sign per docs/lqr.md)",
        _four_numbers, "a list of 4 numbers in [-1e6, 1e6]",
    )
    inertia_s: float = config_field(
        0.5, "s", "normalized inertia M of the design model", TIME_CONSTANT
    )
    design_rega_time_constant_s: float = config_field(
        150.0, "s", "T_a in the design model's A matrix", TIME_CONSTANT
    )
    design_ki_per_s: float = config_field(
        0.4, "1/s", "K_I in the design model's A matrix", GAIN
    )
    q_rega: float = config_field(
        -1.0, "1", "Q(2,2); negative means (C_d / C_a)^2 as in the paper", LQR_WEIGHT
    )
    q_soc: float = config_field(
        -1.0, "1/MWh^2", "Q(4,4); negative means (C_a / E)^2, the paper's 1/E^2 in p.u.",
        LQR_WEIGHT,
    )


@dataclass(frozen=True)
class LookupConfig:
    """Proposed lookup RegD law (paper eq. 11)."""

    kp: float = config_field(1.0, "1", "RegD proportional gain K^D_p", GAIN)
    ki_per_min: float = config_field(0.8, "1/min", "RegD integral gain K^D_I", GAIN)
    bins: int = config_field(500, "", "number N of SoC bins of f_SoC",
                       Range(1, COUNT_MAX, integer=True))
    fsoc_file: str = config_field(
        "", "", "f_SoC file (.npz or .csv); empty means constant_gain"
    )
    constant_gain: float = config_field(
        8.0, "MW/MWh", "f_SoC used for every bin when no table is given", GAIN
    )


INITIAL_SOC_MODES = ("reference", "stratified")


def _initial_soc_mode(value: str) -> bool:
    return value in INITIAL_SOC_MODES


def _weight_grid(value: list) -> bool:
    return len(value) > 0 and all(SOC_WEIGHT.contains(v) for v in value)


def _gain_grid(value: list) -> bool:
    return len(value) > 0 and all(GAIN.contains(v) for v in value)


@dataclass(frozen=True)
class TrainingConfig:
    """Best-hindsight training of the lookup table (paper §III, docs/training.md)."""

    window_ticks: int = config_field(
        450, "ticks", "window length T (450 = 15 min at 2 s)", TICKS
    )
    soc_weight: float = config_field(
        60.0, "1/MWh^2·MW^2", "w_e of J = Σ P_ace² + w_e·e² when not tuned", SOC_WEIGHT
    )
    stride: int = config_field(
        1, "ticks", "distance between window starts t0 of the final training", STRIDE
    )
    gain_max: float = config_field(
        100.0, "MW/MWh", "upper bound K_max of the K_e search (lower bound 0)",
        Range(0, GAIN_MAX, low_open=True),
    )
    coarse_points: int = config_field(
        16, "", "points of the uniform coarse grid over [0, K_max]",
        Range(2, COUNT_MAX, integer=True)
    )
    fine_points: int = config_field(
        8, "", "points of each fine grid around the best point so far",
        Range(1, COUNT_MAX, integer=True)
    )
    fine_levels: int = config_field(
        3, "", "number of successive fine grids", Range(0, COUNT_MAX, integer=True)
    )
    golden_iterations: int = config_field(
        4, "", "golden-section iterations after the fine grids",
        Range(0, COUNT_MAX, integer=True)
    )
    initial_soc: str = config_field(
        "reference", "", "SoC at t0: reference (from the reference run) or stratified "
        "(bin centre i mod N for the i-th window)",
        _initial_soc_mode, "one of " + ", ".join(INITIAL_SOC_MODES),
    )
    reference_gain: float = config_field(
        8.0, "MW/MWh", "constant recharge gain of the reference run that gives the states "
        "at t0", GAIN
    )
    min_bin_windows: int = config_field(
        20, "", "bins with fewer windows are interpolated from their neighbours",
        Range(1, STEP_MAX, integer=True)
    )
    soc_weight_grid: tuple = config_field(
        (1.0, 3.0, 10.0, 30.0, 60.0, 100.0, 300.0, 1000.0), "1/MWh^2·MW^2",
        "w_e values of the exhaustive tuning search", _weight_grid,
        f"a non-empty list of numbers >= 0 up to {_show_number(SOC_WEIGHT_MAX)}",
    )
    tune_stride: int = config_field(
        60, "ticks", "distance between window starts while tuning w_e", STRIDE
    )
    gain_kp_grid: tuple = config_field(
        (0.25, 0.5, 0.75, 1.0), "1", "K^D_p candidates of the gains designed for the 2-s loop",
        _gain_grid, f"a non-empty list of numbers >= 0 up to {_show_number(GAIN_MAX)}",
    )
    gain_ki_grid: tuple = config_field(
        (0.4, 0.8), "1/min", "K^D_I candidates of the gains designed for the 2-s loop",
        _gain_grid, f"a non-empty list of numbers >= 0 up to {_show_number(GAIN_MAX)}",
    )
    max_fast_radius: float = config_field(
        0.9, "1", "largest |z| of the tick-rate poles a designed candidate may have",
        Range(0, 1, low_open=True),
    )


SOC_WEIGHT_SOURCES = ("training", "mpc")


def _soc_weight_source(value: str) -> bool:
    return value in SOC_WEIGHT_SOURCES


SOLVER_PASSES = Range(1, 1000, integer=True)
"""Solves per plan of the MPC."""

MPC_HORIZON = Range(2, TICKS_MAX, integer=True)
"""``mpc.horizon_ticks``: the model needs a stage after the first move (N ≥ 2)."""

MPC_ITERATIONS = Range(100, STEP_MAX, integer=True)
"""``mpc.max_iter``: a warm-started re-solve takes 30–40 iterations and a cold first plan up
to about 300; with a limit of 50 no plan is ever made (every move PJM's, docs/mpc.md)."""

MPC_TOLERANCE = Range(1e-9, 1, text="a number from 1e-9 up to 1")
"""``mpc.eps_abs``, ``mpc.eps_rel``: at 1e-10 every solve stops at ``max_iter`` (4,000)
unconverged; 1e-8 converges (about 90 iterations a re-solve), 1e-9 only in part."""

MPC_COST_SCALE = Range(1, 1e12, text="a number from 1 up to 1e12")
"""``mpc.cost_scale``: far below 1 the objective vanishes against OSQP's tolerances, and any
feasible plan counts as solved (at 1e-300 every solve did, each plan a poor one); at 1 the
gap to Clarabel is 6e-4 (docs/mpc.md, 'Scaling and solver settings')."""

MPC_MIN_BUDGET_S = 0.1
"""Smallest nonzero ``mpc.time_budget_s`` (s): the first plan's cold solves at N = 450 take
0.1–0.6 s, so below this no plan is made on any machine (1e-3 s and 1e-2 s: every move
PJM's). A budget above it that the machine still cannot meet shows in the fallback share
(:data:`agcctl.metrics.MAX_FALLBACK_SHARE`): on a loaded 2-core host 0.1 s did not hold
the first plan either."""


@dataclass(frozen=True)
class MpcConfig:
    """Hindsight MPC reference (docs/mpc.md, 'Formulation')."""

    horizon_ticks: int = config_field(
        450, "ticks", "prediction horizon N (450 = 15 min)", MPC_HORIZON
    )
    replan_ticks: int = config_field(1, "ticks", "replan every m ticks", STRIDE)
    time_budget_s: float = config_field(
        0.0, "s", "solve-time budget per tick, 0 for none (the reference then does not depend "
        "on the machine's speed), else at least 0.1; past it the last good plan is followed",
        Range(0, 1e6, text="a number of seconds from 0 (no budget) up to 1e6"),
    )
    soc_weight_source: str = config_field(
        "training", "", "w_e: training (training.soc_weight, the lookup's) or mpc "
        "(mpc.soc_weight)", _soc_weight_source, "one of " + ", ".join(SOC_WEIGHT_SOURCES),
    )
    soc_weight: float = config_field(
        60.0, "1/MWh^2·MW^2", "w_e of J = Σ P_ace² + w_e·e² when soc_weight_source = mpc",
        SOC_WEIGHT,
    )
    cost_scale: float = config_field(
        3000.0, "1", "the objective is its per-unit mean over the horizon times this "
        "(balances it against the constraints for OSQP's step size)",
        MPC_COST_SCALE,
    )
    eps_abs: float = config_field(1e-5, "1", "OSQP absolute tolerance (per-unit problem)",
                            MPC_TOLERANCE)
    eps_rel: float = config_field(1e-5, "1", "OSQP relative tolerance", MPC_TOLERANCE)
    max_iter: int = config_field(
        4000, "", "OSQP iteration limit per solve", MPC_ITERATIONS
    )
    check_termination: int = config_field(
        10, "", "OSQP checks convergence every this many iterations (at most max_iter)", STRIDE
    )
    polishing: bool = config_field(
        False, "", "OSQP polishing: solve the found active set exactly"
    )
    alpha: float = config_field(
        1.4, "1", "OSQP's ADMM relaxation parameter (OSQP's own default is 1.6)",
        Range(0, 1.99, low_open=True),
    )
    passes: int = config_field(
        2, "", "solves per replan at most; a pass repeats only if stage 0 changes direction",
        SOLVER_PASSES,
    )
    initial_passes: int = config_field(
        5, "", "solves at most for the first plan, while directions or clips change",
        SOLVER_PASSES,
    )
    oracle_passes: int = config_field(
        30, "", "solves at most for the full-horizon oracle, while directions or clips "
        "change", SOLVER_PASSES,
    )
    table_days: float = config_field(
        1.0, "d", "days of the test split (from its start) that the MPC column of "
        "`agcctl table --with-mpc` replays", DAYS,
    )
    table_replan_ticks: int = config_field(
        3, "ticks", "replan interval m of the table's MPC column; its error bar against the "
        "every-tick re-solve is measured on two pieces of error_days each", STRIDE,
    )
    error_days: float = config_field(
        1.0, "d", "length of each of the two test pieces (the first, and the one of largest "
        "mean ACE²) on which the MPC column measures its error bar (at most its span)", DAYS,
    )
    piece_days: float = config_field(
        0.0, "d", "0: the MPC column is one chained replay; else pieces of this many days, "
        "replayed side by side, each after a warm-up of warmup_ticks", Range(
            0, DAYS_MAX, text="0 (one chained replay) or a number of days up to 10000"),
    )
    warmup_ticks: int = config_field(
        1800, "ticks", "warm-up of each later piece of the MPC column from the initial state, "
        "dropped (1800 = 1 h)", Range(0, STEP_MAX, integer=True),
    )


def _non_empty(value: str) -> bool:
    return value != ""


@dataclass(frozen=True)
class CanConfig:
    """CAN bus shared by the real-time runtime and the BES emulator (python-can)."""

    interface: str = config_field(
        "socketcan", "", "python-can interface: socketcan, or virtual (in-process only)",
        _non_empty, "a python-can interface name",
    )
    channel: str = config_field(
        "vcan0", "", "python-can channel (the SocketCAN network interface)",
        _non_empty, "a channel name",
    )
    dbc: str = config_field("", "", "message-set DBC file; empty means configs/bes.dbc")


SPEED = Range(1e-3, 1e6, text="a positive number from 0.001 up to 1e6")
"""Replay speed factors (``runtime.speed``, ``agcctl replay --speed``)."""


@dataclass(frozen=True)
class RuntimeConfig:
    """Real-time replay loop (docs/runtime.md)."""

    speed: float = config_field(
        1.0, "1", "replay speed: 1 = real time (a tick every Δ), N = N times faster", SPEED
    )
    lockstep: bool = config_field(
        False, "", "start each tick as soon as the previous status frame arrived (no clock)"
    )
    status_timeout_s: float = config_field(
        0.5, "s", "longest wait for the status answering a setpoint (paced ticks: at most "
        "half the tick period)", TIMEOUT,
    )
    heartbeat_timeout_s: float = config_field(
        2.5, "s", "the BES counts as lost after this long without a heartbeat", TIMEOUT
    )
    connect_timeout_s: float = config_field(
        10.0, "s", "wait at start-up for the first BES heartbeat", TIMEOUT
    )


@dataclass(frozen=True)
class EmulatorConfig:
    """BES emulator process: runs the [bes] model behind the CAN message set."""

    heartbeat_interval_s: float = config_field(
        1.0, "s", "period of the BES heartbeat frame", TIMEOUT
    )


@dataclass(frozen=True)
class Config:
    """A complete configuration: one storage size with all model and controller settings."""

    name: str = "default"
    simulation: SimulationConfig = field(default_factory=SimulationConfig)
    generator: GeneratorConfig = field(default_factory=GeneratorConfig)
    bes: BesConfig = field(default_factory=BesConfig)
    agc: AgcConfig = field(default_factory=AgcConfig)
    pjm: PjmConfig = field(default_factory=PjmConfig)
    lqr: LqrConfig = field(default_factory=LqrConfig)
    lookup: LookupConfig = field(default_factory=LookupConfig)
    training: TrainingConfig = field(default_factory=TrainingConfig)
    mpc: MpcConfig = field(default_factory=MpcConfig)
    can: CanConfig = field(default_factory=CanConfig)
    runtime: RuntimeConfig = field(default_factory=RuntimeConfig)
    emulator: EmulatorConfig = field(default_factory=EmulatorConfig)
    law_sections: dict[str, Any] = field(default_factory=dict, hash=False)
    """The sections of registered laws (:data:`LAW_SECTIONS`) that the file sets, by name."""

    def law_section(self, name: str) -> Any:
        """The parameters of the law ``name`` that this configuration gives.

        A built-in law's section is the field of that name (``cfg.law_section("pjm")`` is
        ``cfg.pjm``); a registered law's is its ``[name]`` section of the file, or its
        declared defaults where the file has none.

        Args:
            name: A section of :data:`SECTIONS` or :data:`LAW_SECTIONS`.

        Returns:
            The section, an instance of its declared dataclass.

        Raises:
            ConfigError: If no section of that name is declared.

        """
        if name in SECTIONS:
            return getattr(self, name)
        if name not in LAW_SECTIONS:
            raise ConfigError(f"no config section [{name}]: no registered law declares one")
        if name in self.law_sections:
            return self.law_sections[name]
        return LAW_SECTIONS[name]()


SECTIONS: dict[str, type] = {
    f.name: f.default_factory  # type: ignore[misc]
    for f in dataclasses.fields(Config)
    if f.name not in ("name", "law_sections")
}
"""The built-in sections of a config file, by name, with their dataclasses."""

LAW_SECTIONS: dict[str, type] = {}
"""The sections of the registered laws that are not built in (``[pisoc]``), by law name:
each the law's ``config_type`` (:func:`declare_law_section`)."""

_FIELD_TYPES = (bool, int, float, str, tuple)


def declare_law_section(name: str, cls: type) -> None:
    """Make ``[name]`` a section of the config files, read into ``cls``.

    Called by :func:`agcctl.controllers.registry.register_law` for a law with a
    ``config_type``. The section is declared like the built-in ones: a frozen dataclass
    whose every field is a :func:`config_field` (a default of type bool, int, float, str
    or tuple, a unit, a doc and the accepted values), so its values are validated and
    listed (``agcctl config-keys``) the same way.

    Args:
        name: The law's name, which is the section's.
        cls: The section's dataclass.

    Raises:
        ValueError: If ``cls`` is not such a dataclass, or ``name`` is a built-in section of
            another type or the section of another registered law.

    """
    if name in SECTIONS:
        if SECTIONS[name] is not cls:
            raise ValueError(f"law {name!r}: [{name}] is a built-in section of another type")
        return
    if name in LAW_SECTIONS or name in ("name", "law_sections"):
        raise ValueError(f"law {name!r}: the config section [{name}] is already declared")
    if not (dataclasses.is_dataclass(cls) and isinstance(cls, type)
            and cls.__dataclass_params__.frozen):  # type: ignore[attr-defined]
        raise ValueError(f"law {name!r}: config_type must be a frozen dataclass, got {cls!r}")
    for f in dataclasses.fields(cls):
        if not {"unit", "doc", "check", "expected"} <= set(f.metadata):
            raise ValueError(f"law {name!r}: {cls.__name__}.{f.name} is not declared with "
                             "agcctl.config.config_field")
        if type(f.default) not in _FIELD_TYPES:
            raise ValueError(f"law {name!r}: {cls.__name__}.{f.name}: the default "
                             f"{f.default!r} is not a bool, int, float, str or tuple")
    LAW_SECTIONS[name] = cls


def _section_type(name: str) -> type | None:
    """The dataclass of section ``name``: built-in or a registered law's; None if neither."""
    return SECTIONS.get(name) or LAW_SECTIONS.get(name)


def _type_ok(value: Any, default: Any) -> bool:
    if isinstance(default, bool):
        return isinstance(value, bool)
    if isinstance(default, int):
        return isinstance(value, int) and not isinstance(value, bool)
    if isinstance(default, float):
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if isinstance(default, str):
        return isinstance(value, str)
    if isinstance(default, tuple):
        return isinstance(value, list)
    return False


def _type_name(default: Any) -> str:
    return {bool: "true or false", int: "an integer", float: "a number", str: "a string",
            tuple: "a list"}[type(default)]


RENAMED_KEYS = {"lqr.rega_weight": "lqr.q_rega", "lqr.soc_weight": "lqr.q_soc",
                "lookup.table": "lookup.fsoc_file"}
"""Keys of earlier releases that are still read, under their new name, with one
deprecation line on stderr the first time each is met in a process: ``soc_weight`` is w_e
in ``[training]`` and ``[mpc]`` but was Q(4,4) in ``[lqr]``; "table" is the performance
table of ``agcctl table``, the lookup law's gains are its f_SoC file."""

_DEPRECATION_SAID: set[str] = set()


def say_deprecated(old: str, new: str) -> None:
    """Print ``agcctl: warning: OLD is deprecated, read as NEW; rename it`` once per process.

    Args:
        old: The old name where it was met (``FILE: section.key``, ``--option``).
        new: Its current name.

    """
    if old not in _DEPRECATION_SAID:
        _DEPRECATION_SAID.add(old)
        print(f"agcctl: warning: {old} is deprecated, read as {new}; rename it",
              file=sys.stderr)


def _renamed(source: str, section: str, key: str, values: dict) -> str:
    """The current name of ``section.key``; an old name is said once and must not be doubled."""
    new = RENAMED_KEYS.get(f"{section}.{key}")
    if new is None:
        return key
    new_key = new.split(".", 1)[1]
    if new_key in values:
        raise ConfigError(f"{source}: {section}.{key}: renamed {new}, which is set too; "
                          "remove the old key")
    say_deprecated(f"{source}: {section}.{key}", new)
    return new_key


def _build_section(source: str, section: str, cls: type, values: Any) -> Any:
    if not isinstance(values, dict):
        raise ConfigError(f"{source}: [{section}] must be a table, got {values!r}")
    known = {f.name: f for f in dataclasses.fields(cls)}
    kwargs: dict[str, Any] = {}
    for old_key, value in values.items():
        key = _renamed(source, section, old_key, values)
        where = f"{source}: {section}.{key}"
        if key not in known:
            raise ConfigError(
                f"{where}: unknown key; expected one of {', '.join(sorted(known))}"
            )
        kwargs[key] = field_value(where, value, known[key])
    return cls(**kwargs)


def field_value(where: str, value: Any, declared: dataclasses.Field) -> Any:
    """Check a value read from a TOML file against its field (:func:`config_field`).

    Args:
        where: The file and key, for the message (``FILE: section.key``).
        value: The value as TOML gave it.
        declared: The field: its default gives the type, its metadata the accepted values.

    Returns:
        The value in the field's type (a list as a tuple, an integer as a float for a
        float field).

    Raises:
        ConfigError: ``WHERE = VALUE: expected WHAT`` for a wrong type, a value that is
            not finite or one outside the accepted values.

    """
    meta, default = declared.metadata, declared.default
    if not _type_ok(value, default):
        raise ConfigError(f"{where} = {value!r}: expected {_type_name(default)}")
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(f"{where} = {value!r}: expected a finite number")
    check = meta.get("check")
    if check is not None and not check(value):
        raise ConfigError(f"{where} = {value!r}: expected {meta['expected']}")
    return tuple(value) if isinstance(default, tuple) else (
        float(value) if isinstance(default, float) else value
    )


REQUIRED_KEYS = ("bes.power_mw", "bes.duration_min")
"""Keys every config file must set: the storage size is never implied."""


def config_from_dict(data: dict, source: str = "<config>", name: str = "default") -> Config:
    """Build and validate a :class:`Config` from a parsed TOML mapping.

    Args:
        data: Mapping of section name to a mapping of key to value.
        source: Name used in error messages (usually the file path).
        name: Name of the configuration (usually the file stem).

    Returns:
        The validated configuration; sections or keys that are absent keep their defaults.

    Raises:
        ConfigError: On an unknown section or key, a wrong type, a value out of range, or
            a missing required key (:data:`REQUIRED_KEYS`).
    """
    sections: dict[str, Any] = {}
    law_sections: dict[str, Any] = {}
    for section, values in data.items():
        cls = _section_type(section)
        if cls is None:
            raise ConfigError(
                f"{source}: unknown section [{section}]; expected one of "
                + ", ".join([*SECTIONS, *LAW_SECTIONS])
                + " (a law's own section needs its plug-in: -p MODULE, AGCCTL_PLUGINS or an "
                "agcctl.laws entry point; agcctl laws lists the registered ones)"
            )
        into = sections if section in SECTIONS else law_sections
        into[section] = _build_section(source, section, cls, values)
    for key in REQUIRED_KEYS:
        section, field_name = key.split(".")
        if field_name not in data.get(section, {}):
            raise ConfigError(
                f"{source}: {key}: missing required key (the storage size must be given)"
            )
    config = Config(name=name, **sections, law_sections=law_sections)
    _check_consistency(config, source)
    return config


def _check_consistency(config: Config, source: str) -> None:
    bes = config.bes
    if bes.soc_min_fraction >= bes.soc_max_fraction:
        raise ConfigError(
            f"{source}: bes.soc_min_fraction = {bes.soc_min_fraction!r}: expected less than "
            f"bes.soc_max_fraction = {bes.soc_max_fraction!r}"
        )
    if not bes.soc_min_fraction <= bes.initial_soc_fraction <= bes.soc_max_fraction:
        raise ConfigError(
            f"{source}: bes.initial_soc_fraction = {bes.initial_soc_fraction!r}: expected "
            f"within [soc_min_fraction, soc_max_fraction]"
        )
    if config.runtime.heartbeat_timeout_s <= config.emulator.heartbeat_interval_s:
        raise ConfigError(
            f"{source}: runtime.heartbeat_timeout_s = {config.runtime.heartbeat_timeout_s!r}: "
            f"expected more than emulator.heartbeat_interval_s = "
            f"{config.emulator.heartbeat_interval_s!r}"
        )
    _check_mpc(config.mpc, config.simulation.dt_s, source)
    if abs(config.generator.initial_mw) > config.generator.capacity_mw:
        raise ConfigError(
            f"{source}: generator.initial_mw = {config.generator.initial_mw!r}: expected "
            f"within ±capacity_mw"
        )


def _check_mpc(mpc: MpcConfig, dt_s: float, source: str) -> None:
    """Refuse ``[mpc]`` settings under which no solve can succeed (every move a fallback)."""
    check_day_ticks(f"{source}: mpc.table_days =", mpc.table_days, dt_s)
    check_day_ticks(f"{source}: mpc.error_days =", mpc.error_days, dt_s)
    if mpc.piece_days:
        check_day_ticks(f"{source}: mpc.piece_days =", mpc.piece_days, dt_s)
    for key in ("replan_ticks", "table_replan_ticks"):
        if getattr(mpc, key) > mpc.horizon_ticks:  # else the plan runs out: PJM's moves
            raise ConfigError(
                f"{source}: mpc.{key} = {getattr(mpc, key)!r}: expected at most "
                f"mpc.horizon_ticks = {mpc.horizon_ticks!r}"
            )
    if mpc.check_termination > mpc.max_iter:  # OSQP would never check: no solve converges
        raise ConfigError(
            f"{source}: mpc.check_termination = {mpc.check_termination!r}: expected at most "
            f"mpc.max_iter = {mpc.max_iter!r}"
        )
    if 0 < mpc.time_budget_s < MPC_MIN_BUDGET_S:
        raise ConfigError(
            f"{source}: mpc.time_budget_s = {mpc.time_budget_s!r}: expected 0 (no budget) or "
            f"at least {_show_number(MPC_MIN_BUDGET_S)} s (no solve fits in less)"
        )


_SHADOWS_SAID: set[str] = set()


def _say_shadowed(name: str, path: Path) -> None:
    """Say once per process that a file of this folder is read in place of a shipped size.

    Only for a bare name (``size-200mw-15min``, no folder): ``./size-200mw-15min`` says
    the file is meant.
    """
    shipped = next((c for c in (CONFIG_DIR / name, CONFIG_DIR / f"{name}.toml")
                    if "/" not in name and c.is_file()), None)
    if shipped is None or shipped.resolve() == path.resolve() or name in _SHADOWS_SAID:
        return
    _SHADOWS_SAID.add(name)
    print(f"agcctl: warning: {name}: reading the file {name} of this folder, not the shipped "
          f"size {shipped}; give ./{name} to mean the file, or rename it", file=sys.stderr)


def resolve_config_path(name_or_path: str | Path | None) -> Path:
    """Find a config file by path, or by name under ``configs/`` (``.toml`` optional).

    Args:
        name_or_path: A file path, a size name such as ``size-300mw-15min``, or None for
            the default size.

    Returns:
        Path of an existing config file. A file of this folder named like a shipped size
        is read in its place, with one warning line.

    Raises:
        ConfigError: If no such file exists (a folder is not one).

    """
    if name_or_path is None:
        name_or_path = DEFAULT_SIZE
    path = Path(name_or_path)
    candidates = [path, CONFIG_DIR / path, CONFIG_DIR / f"{path}.toml"]
    for candidate in candidates:
        if candidate.is_file():
            if candidate is path:
                _say_shadowed(str(name_or_path), path)
            return candidate
    if path.is_dir():
        raise ConfigError(f"{name_or_path}: is a folder; expected a TOML config file or one of: "
                          + ", ".join(SIZE_NAMES))
    raise ConfigError(
        f"{name_or_path}: config file not found (give a path or one of: "
        + ", ".join(SIZE_NAMES) + ")"
    )


def load_config(name_or_path: str | Path | None = None) -> Config:
    """Load and validate a configuration file.

    Args:
        name_or_path: A path, a size name under ``configs/``, or None for the default size.

    Returns:
        The validated configuration.

    Raises:
        ConfigError: If the file is missing, is not valid TOML, or fails validation.

    """
    path = resolve_config_path(name_or_path)
    return config_from_dict(read_toml(path), source=str(path), name=path.stem)


def read_toml(path: Path) -> dict[str, Any]:
    """The TOML document of a file.

    Raises:
        ConfigError: ``PATH: not valid TOML: …`` or ``PATH: cannot read: …``.

    """
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read: {exc}") from None


def config_to_dict(config: Config) -> dict[str, dict[str, Any]]:
    """Return the configuration as a TOML-ready nested mapping (sections only)."""
    out: dict[str, dict[str, Any]] = {}
    for section in [*SECTIONS, *config.law_sections]:
        values = dataclasses.asdict(config.law_section(section))
        out[section] = {k: list(v) if isinstance(v, tuple) else v for k, v in values.items()}
    return out


def describe_fields() -> list[tuple[str, str, Any, str, str]]:
    """List every config key as (key, unit, default, meaning, allowed range).

    The built-in sections first, then those of the registered laws (:data:`LAW_SECTIONS`).
    """
    rows = []
    for section, cls in [*SECTIONS.items(), *LAW_SECTIONS.items()]:
        for f in dataclasses.fields(cls):
            rows.append((f"{section}.{f.name}", f.metadata["unit"], f.default,
                         f.metadata["doc"], f.metadata["expected"]))
    return rows


def field_range(key: str) -> Range:
    """The :class:`Range` of a numeric config key such as ``training.stride``.

    Raises:
        KeyError: If the key is unknown or not a plain number.
    """
    section, name = key.split(".")
    cls = _section_type(section)
    if cls is None:
        raise KeyError(f"{key}: no such config section")
    for f in dataclasses.fields(cls):
        if f.name == name and f.metadata.get("range") is not None:
            return f.metadata["range"]
    raise KeyError(f"{key}: no numeric config key with a range")


def check_value(name: str, value: Any, accepted: Range) -> Any:
    """Return ``value`` if ``accepted`` holds it, else raise one line naming it.

    Args:
        name: What the value is, e.g. ``--stride`` or ``soc_weight``.
        value: The value.
        accepted: Its range.

    Raises:
        ConfigError: ``NAME VALUE: expected WHAT``.
    """
    if not accepted.contains(value):
        raise ConfigError(f"{name} {value!r}: expected {accepted.expected}")
    return value


def option_type(flag: str, accepted: Range | str) -> Callable[[str], Any]:
    """An argparse ``type`` that parses a numeric option and checks its range.

    The shared validator of every numeric command-line option: an option that overrides a
    config key (``--stride``) takes that key's range, others one of the ranges above
    (``--train-days``: :data:`DAYS`). It raises :class:`~agcctl.errors.OptionError`, which
    argparse does not catch, so that :func:`agcctl.cli.app.main` reports it as the one line
    ``agcctl: error: --stride 0: expected a positive integer up to 1000000000``.

    Args:
        flag: The option, for the message.
        accepted: A :class:`Range`, or the config key whose range applies.

    Returns:
        The parser of the option's text: an int for an integer range, else a float.
    """
    rng = field_range(accepted) if isinstance(accepted, str) else accepted

    def parse(text: str) -> Any:
        try:
            value = int(text) if rng.integer else float(text)
        except ValueError:
            raise OptionError(f"{flag} {text!r}: expected {rng.expected}") from None
        try:
            return check_value(flag, value, rng)
        except ConfigError as exc:
            raise OptionError(str(exc)) from None

    parse.__name__ = rng.expected  # argparse names the type in some of its own messages
    parse.accepted = rng  # type: ignore[attr-defined]  # for tests that enumerate the options
    return parse
