"""Columns of the performance table that a user adds: a registered law with its own config.

``agcctl table --controller NAME[=CONFIG]`` and ``run_table(controllers=[(NAME, CONFIG)])``
add one column per pair: the law ``NAME`` built from ``CONFIG`` (a :class:`Config`, a
config file or a size name; None: the row's config). The column runs on the row's test
split from the row's initial state, beside the built-in columns; its regret against the
MPC comes with ``--with-mpc`` like theirs, since it is one of the row's rivals
(:func:`agcctl.perftable.run.rivals`). A config of its own must be for the row's plant:
anything else is no column of that row, and is refused.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from agcctl.config import Config, config_to_dict, load_config
from agcctl.errors import ConfigError
from agcctl.fsoc_file import COMPATIBILITY_SECTIONS, TableFile, check_compatible

__all__ = ["ColumnSpec", "ControllerColumn", "Rival", "check_same_plant", "column_rival",
           "controller_columns"]

Rival = tuple[Config, str, "np.ndarray | None"]
"""A causal controller of a table row: its configuration, controller name and f_SoC table
(None for a controller without one)."""

ColumnSpec = tuple[str, "Config | str | Path | None"]
"""A column to add: ``(law name, config)``; the config is a :class:`Config`, a config file
or size name, or None for the row's."""

TAKEN = ("proposed", "lqr", "pjm", "lqr_designed", "proposed_designed", "mpc")
"""Column names of the table's own columns, which an added column cannot take."""


@dataclass(frozen=True)
class ControllerColumn:
    """An added column.

    Attributes:
        column: Its name in the table: the law's name, with ``-<config name>`` for a config
            of its own.
        law: The registered law.
        cfg: Its configuration; None means the row's.

    """

    column: str
    law: str
    cfg: Config | None

    def describe(self, row: Config) -> dict[str, str]:
        """``{"controller": law, "config": config name}`` for the row ``row`` (JSON-ready)."""
        return {"controller": self.law, "config": (self.cfg or row).name}


def controller_columns(specs: Sequence[ColumnSpec]) -> list[ControllerColumn]:
    """The columns of ``(name, config)`` pairs, each config loaded.

    Raises:
        AgcctlError: For a law that is not registered, a config that cannot be loaded, or
            two columns (or a column and one of the table's own) of one name.

    """
    from agcctl.controllers.registry import get_law

    out: list[ControllerColumn] = []
    for law, config in specs:
        get_law(law)
        cfg = config if isinstance(config, Config) or config is None else load_config(config)
        column = law if cfg is None else f"{law}-{cfg.name}"
        if column in TAKEN or column in [c.column for c in out]:
            raise ConfigError(f"--controller {law}" + ("" if cfg is None else f"={config}")
                              + f": the table has a column {column!r} already")
        out.append(ControllerColumn(column, law, cfg))
    return out


def check_same_plant(row: Config, column: ControllerColumn) -> None:
    """Refuse a column whose config is for another plant than the row's.

    The plant is every key of :data:`agcctl.fsoc_file.COMPATIBILITY_SECTIONS` (tick,
    generator, BES with its initial SoC, RegA path): the column runs on the row's test
    split from the row's initial state, so only its law may differ.

    Raises:
        ConfigError: ``--controller NAME=CONFIG: CONFIG is for another plant than SIZE
            (bes.power_mw = 100 there, 200 in SIZE)``.

    """
    if column.cfg is None:
        return
    mine, theirs = config_to_dict(column.cfg), config_to_dict(row)
    for section in COMPATIBILITY_SECTIONS:
        for key, value in theirs[section].items():
            if mine[section][key] != value:
                raise ConfigError(
                    f"--controller {column.law}={column.cfg.name}: {column.cfg.name} is for "
                    f"another plant than {row.name} ({section}.{key} = "
                    f"{mine[section][key]!r} there, {value!r} in {row.name}); a column's "
                    "config must be for the row's plant")


def column_rival(column: ControllerColumn, row: Config, trained: TableFile) -> Rival:
    """The column's controller in the row ``row`` whose f_SoC is ``trained``.

    The lookup law runs the row's trained f_SoC where that was trained for the column's
    very config (plant, K^D_p, K^D_I, bins), as the Proposed column does; otherwise, and for
    every other law, the column's config's own rule
    (:func:`agcctl.controllers.build_controller`).

    Raises:
        ConfigError: If the column is for another plant (:func:`check_same_plant`).

    """
    check_same_plant(row, column)
    cfg = column.cfg or row
    table = None
    if column.law == "lookup":
        try:
            check_compatible(trained, cfg, f"the f_SoC trained for {row.name}")
            table = trained.f_soc
        except ConfigError:
            table = None
    return cfg, column.law, table
