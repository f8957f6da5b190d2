"""Options that several commands share, each defined once.

Every command module (``agcctl/cli/*.py``, and the runtime's commands, which plug in through
the ``agcctl.commands`` entry-point group) adds these with the functions here, the way
python-can's ``can/cli.py`` gives every tool the same bus options. The module imports
nothing of the command modules, so the imports run one way.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from agcctl.config import DEFAULT_SIZE, SIZE_NAMES, SPLITS, Config, say_deprecated
from agcctl.errors import ConfigError

if TYPE_CHECKING:
    from agcctl.controllers.base import AgcController
    from agcctl.data.eras import Era

__all__ = ["GAINS", "add_ace_input", "add_config", "add_era", "add_gains", "add_no_progress",
           "add_pjm_dir", "add_renamed_option", "comma_list", "command_line_controller",
           "command_line_era"]


def comma_list(text: str, option: str, expected: str) -> list[str]:
    """The items of a comma-separated option value, each stripped of blanks.

    Args:
        text: The option's value, e.g. ``10,30,100``.
        option: The option, for the message (``--soc-weights``).
        expected: What the value should be, for the message.

    Returns:
        The items, none of them empty.

    Raises:
        ConfigError: ``OPTION 'TEXT': expected EXPECTED`` for a value without items, or
            ``OPTION 'TEXT': item K is empty; expected EXPECTED`` (K counted from 1).

    """
    if not text.strip():
        raise ConfigError(f"{option} {text!r}: expected {expected}")
    items = [item.strip() for item in text.split(",")]
    if "" in items:
        raise ConfigError(f"{option} {text!r}: item {items.index('') + 1} is empty; expected "
                          f"{expected}")
    return items


def add_config(parser: argparse.ArgumentParser, what: str = "") -> None:
    """Add ``--config FILE|SIZE``: a TOML config file or the name of a shipped size.

    Args:
        parser: The command's parser.
        what: What the command reads from the config, for the help text.

    """
    parser.add_argument(
        "--config", metavar="FILE|SIZE", default=None,
        help=(f"{what}; " if what else "") + "TOML config file or size name ("
        + ", ".join(SIZE_NAMES) + f"); default {DEFAULT_SIZE}")


def add_ace_input(parser: argparse.ArgumentParser, npy: bool = False) -> None:
    """Add ``--data FILE``, ``--split`` and ``--era``: the uncorrected ACE a command runs on.

    Args:
        parser: The command's parser.
        npy: The command also reads a ``.npy`` array of MW per tick.

    """
    parser.add_argument(
        "--data", metavar="FILE", default=None,
        help="ACE data: canonical CSV/parquet (timestamp, ace_mw)"
        + (" or a .npy array of MW per tick" if npy else "")
        + "; default: the embedded synthetic dataset")
    parser.add_argument(
        "--split", choices=SPLITS, default=None,
        help="part of the data (default: test, the last 15 days, for the embedded data; "
        "all for a user file)")
    add_era(parser)


def add_era(parser: argparse.ArgumentParser) -> None:
    """Add ``--era 2016|2020``: the PJM RegD era of the embedded data and of the PJM law."""
    from agcctl.data.eras import DEFAULT_ERA, ERAS  # pandas: only for the commands that read data

    parser.add_argument(
        "--era", choices=tuple(ERAS), default=None,
        help="PJM RegD era: the embedded synthetic dataset fitted to that era's real RegD and "
        "that era's PJM law (2016: pre-2017, neutrality over 15 min always on; 2020: "
        f"post-2017 conditional neutrality over 30 min); default {DEFAULT_ERA} with the "
        "config's PJM law (docs/synthetic-data.md, 'Eras')")


def command_line_era(cfg: Config, era: str | None, data: object = None
                     ) -> tuple[Config, Era, str]:
    """The config and era of ``--era``, and what the run's data and PJM law are, in words.

    ``--era E`` puts era E's PJM law into the config (``pjm.conditional``,
    ``pjm.neutrality_horizon_s``) and, for the embedded data, selects E's synthetic
    dataset. Without it the embedded data is the default era's and the config's law stays
    as it is (the default config's law is the default era's).

    Args:
        cfg: Configuration.
        era: The ``--era`` value, or None.
        data: The command's ``--data`` file, or None for the embedded dataset.

    Returns:
        ``(config, era, description)``.

    """
    from agcctl.data.eras import DEFAULT_ERA, ERAS, law_text

    chosen = ERAS[era or DEFAULT_ERA]
    law = law_text(cfg.pjm) + " of the config"
    if era is not None and chosen.law_differs_from(cfg.pjm):
        cfg = chosen.loop_config(cfg)
        law = law_text(cfg.pjm) + " (--era replaces the config's pjm.conditional and "
        law += "pjm.neutrality_horizon_s)"
    if data is not None:
        return cfg, chosen, law
    return cfg, chosen, f"era {chosen.name}: {chosen.surrogate_text}; {law}"


def add_no_progress(parser: argparse.ArgumentParser, what: str = "progress bars") -> None:
    """Add ``--no-progress``: switch off the command's progress display.

    Args:
        parser: The command's parser.
        what: What is switched off, for the help text.

    """
    parser.add_argument("--no-progress", action="store_true", help=f"no {what}")


def add_pjm_dir(parser: argparse.ArgumentParser) -> None:
    """Add ``--pjm-dir``, the folder of the real PJM files, to a command."""
    parser.add_argument("--pjm-dir", type=Path, default=None,
                        help="folder of the real PJM files (default ../shared/data/pjm or "
                        "$AGCCTL_PJM_DATA)")


def add_renamed_option(parser: argparse.ArgumentParser, old: str, new: str) -> None:
    """Accept the old name of a renamed option: it sets the new one, with a deprecation line.

    Args:
        parser: The command's parser, which already has ``new``.
        old: The option's earlier name (hidden from ``--help``).
        new: Its current name.

    """
    dest = new.lstrip("-").replace("-", "_")

    class Renamed(argparse.Action):
        def __call__(self, parser, namespace, values, option_string=None):
            say_deprecated(old, new)
            setattr(namespace, dest, values)

    parser.add_argument(old, dest=dest, action=Renamed, help=argparse.SUPPRESS)


GAINS = ("paper", "designed")
"""Choices of ``--gains``: the config's K^D_p, K^D_I, or those designed for the 2-s loop."""


def add_gains(parser: argparse.ArgumentParser) -> None:
    """Add ``--gains paper|designed`` (the lookup controller's K^D_p, K^D_I and f_SoC)."""
    parser.add_argument("--gains", choices=GAINS, default="paper",
                        help="lookup controller: paper = the config's K^D_p, K^D_I (default); "
                        "designed = the gains designed for the 2-s loop with their trained "
                        "f_SoC, shipped per size (docs/training.md)")


def command_line_controller(cfg: Config, name: str, fsoc: str | None, gains: str = "paper"
                            ) -> tuple[AgcController, str]:
    """The controller of ``--controller NAME [--fsoc FILE] [--gains G]``, and its f_SoC in words.

    The lookup law's f_SoC follows :func:`agcctl.controllers.lookup.command_line_table`, or
    with ``gains = "designed"`` :func:`agcctl.controllers.lookup.designed_gains`; a file
    given to another law is read (so a bad file is named) and then refused by
    :func:`agcctl.controllers.build_controller`, which says the law has no table.

    Args:
        cfg: Configuration.
        name: A registered law.
        fsoc: The ``--fsoc`` file, or None.
        gains: ``"paper"`` or ``"designed"`` (lookup only).

    Returns:
        ``(controller, description)``; the description is empty for a law without f_SoC.

    Raises:
        ConfigError: For designed gains of another law, or with ``--fsoc``, or for a size
            that ships none.

    """
    from agcctl.controllers import build_controller  # imported here: numba, slow to load
    from agcctl.controllers.lookup import command_line_table, designed_gains, load_table

    if gains == "designed":
        if name != "lookup" or fsoc is not None:
            raise ConfigError("--gains designed: only for --controller lookup, without --fsoc "
                              "(the designed gains come with their own f_SoC)")
        designed, table, said = designed_gains(cfg)
        return build_controller(designed, name, table), said
    if name == "lookup":
        table, said = command_line_table(cfg, fsoc)
        return build_controller(cfg, name, table), said
    table = None if fsoc is None else load_table(fsoc, cfg.lookup.bins, cfg)
    return build_controller(cfg, name, table), ""
