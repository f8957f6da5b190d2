"""The eras of PJM's RegD rule: the law the PJM controller runs and the surrogate of its data.

PJM changed the RegD signal on 9 January 2017. Before, its energy was held neutral over
every 15 minutes; since, the neutrality feedback acts only while RegA is saturated
(conditional neutrality, over 30 minutes). The regulation the two rules produce differs
far more than any parameter of the loop (docs/synthetic-data.md), so the project keeps
one calibrated surrogate ACE per era, and an era names both: a run of era 2020 runs the
post-2017 law on the surrogate fitted to the July 2020 RegD days, a run of era 2016 the
pre-2017 law on the surrogate fitted to the March 2016 week. The default is
:data:`DEFAULT_ERA`, the paper's rule (docs/synthetic-data.md, "Eras").
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from agcctl.config import Config, PjmConfig
from agcctl.data import pjm_files
from agcctl.resources import data_dir

__all__ = ["CONDITIONAL_SINCE", "DEFAULT_ERA", "ERAS", "ERA_2016", "ERA_2020", "Era",
           "POST_2017_PJM", "PRE_2017_PJM", "era_of_day", "era_span", "law_text"]

CONDITIONAL_SINCE = pd.Timestamp("2017-01-09")
"""PJM's conditional-neutrality RegD in force from this day; before it, 15-min neutrality."""

PRE_2017_PJM = PjmConfig(conditional=False, neutrality_horizon_s=900.0)
"""PJM RegD law before 9 Jan 2017: neutrality always on, over 15 minutes."""

POST_2017_PJM = PjmConfig()
"""PJM RegD law since 9 Jan 2017: the project's default, conditional neutrality over 30 min."""


@dataclass(frozen=True)
class Era:
    """A period of PJM's RegD rule: its law, its surrogate ACE, its real record.

    Attributes:
        name: What ``--era`` takes (the year of the real RegD days).
        law: ``pre-2017`` or ``post-2017``, for messages and reports.
        pjm: The RegD law; its ``conditional`` and ``neutrality_horizon_s`` replace a
            configuration's (:meth:`loop_config`).
        regd_file: The real RegD file (:mod:`agcctl.data.pjm_files`).
        regd_days: Its days, for labels.
        hourly_month: Month of PJM's hourly mileage file that matches the RegD days, or None
            where the file has none.
        omitted: ``(key, why)`` of each calibration statistic the era cannot compare.

    """

    name: str
    law: str
    pjm: PjmConfig
    regd_file: str
    regd_days: str
    hourly_month: str | None
    omitted: tuple[tuple[str, str], ...]

    @property
    def params_path(self) -> Path:
        """The surrogate's parameter file, ``data/synthetic-<name>.toml``."""
        return data_dir() / f"synthetic-{self.name}.toml"

    @property
    def surrogate_text(self) -> str:
        """What the era's synthetic dataset is, for messages."""
        return f"synthetic surrogate fitted to the {self.regd_days} RegD days"

    def loop_config(self, cfg: Config | None = None) -> Config:
        """``cfg`` (default: the default sizes) under this era's RegD law."""
        cfg = cfg or Config(name=f"calibration-{self.law}")
        return dataclasses.replace(cfg, pjm=dataclasses.replace(
            cfg.pjm, conditional=self.pjm.conditional,
            neutrality_horizon_s=self.pjm.neutrality_horizon_s))

    def law_differs_from(self, pjm: PjmConfig) -> bool:
        """Whether the RegD law ``pjm`` is not this era's (:meth:`loop_config` changes it)."""
        return (pjm.conditional, pjm.neutrality_horizon_s) != (
            self.pjm.conditional, self.pjm.neutrality_horizon_s)


ERA_2016 = Era(
    "2016", "pre-2017", PRE_2017_PJM, pjm_files.REGD_2016, "2016-03-01..07", "2016-03",
    (("rega_mileage", "the March 2016 hourly file gives RegA mileage of the RegD days' own "
      "month (rega_mileage_march)"),))
"""The March 2016 RegD week under the pre-2017 law (``data/synthetic-2016.toml``)."""

ERA_2020 = Era(
    "2020", "post-2017", POST_2017_PJM, pjm_files.REGD_2020, "2020-07-16/17/22", None,
    (("regd_mileage_march", "PJM's hourly mileage file ends 2017-02: no hourly RegD "
      "mileage of 2020 (regd_mileage, from the 2-s days, remains)"),
     ("rega_mileage_march", "PJM's hourly mileage file ends 2017-02: no RegA mileage of "
      "2020; rega_mileage of the 2017-08 RegA (post-2017, weight 0) is reported instead")))
"""The July 2020 RegD days under the post-2017 law (``data/synthetic-2020.toml``)."""

ERAS = {era.name: era for era in (ERA_2016, ERA_2020)}
"""The eras by ``--era`` name."""

DEFAULT_ERA = "2020"
"""The era of the default data and of the default PJM law: the post-2017 rule the paper
studies and PJM runs today (docs/synthetic-data.md, "Eras")."""


def law_text(pjm: PjmConfig) -> str:
    """A PJM RegD law in words, with the era it is (if it is one), for messages."""
    kind = "conditional" if pjm.conditional else "unconditional"
    words = f"{kind} neutrality over {pjm.neutrality_horizon_s / 60:g} min"
    for era in ERAS.values():
        if not era.law_differs_from(pjm):
            return f"PJM {era.law} RegD law ({words})"
    return f"PJM RegD law of no era ({words})"


def era_of_day(day: pd.Timestamp) -> Era:
    """The era whose RegD rule was in force on ``day``."""
    return ERA_2016 if day < CONDITIONAL_SINCE else ERA_2020


def era_span(first: pd.Timestamp, last: pd.Timestamp) -> str:
    """Which era(s) a record from ``first`` to ``last`` belongs to, in words."""
    eras = {era_of_day(first).name, era_of_day(last).name}
    if len(eras) == 2:
        return (f"2016 and 2020: the record spans PJM's RegD rule change of "
                f"{CONDITIONAL_SINCE:%Y-%m-%d} (pre-2017 law before it, post-2017 after)")
    era = era_of_day(first)
    side = "before" if era is ERA_2016 else "since"
    return (f"{era.name} (PJM {era.law} RegD law, in force {side} "
            f"{CONDITIONAL_SINCE:%Y-%m-%d}; --era {era.name})")
