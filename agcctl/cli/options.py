"""Options that several commands share, each defined once.

Every command module (``agcctl/cli/*.py``, and the runtime's commands, which plug in through
the ``agcctl.commands`` entry-point group) adds these with the functions here, the way
python-can's ``can/cli.py`` gives every tool the same bus options. The module imports
nothing of the command modules, so the imports run one way.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from agcctl.config import DEFAULT_SIZE, SIZE_NAMES, SPLITS, Config, say_deprecated
from agcctl.errors import ConfigError, OptionError

if TYPE_CHECKING:
    import numpy as np

    from agcctl.controllers.base import AgcController
    from agcctl.data.eras import Era

__all__ = ["GAINS", "ControllerChoice", "add_ace_input", "add_config", "add_controller",
           "add_controller_columns", "add_era", "add_gains", "add_law_table", "add_no_progress",
           "add_pjm_dir", "add_plugins", "add_renamed_option", "comma_list",
           "command_line_controller", "command_line_era", "command_line_table",
           "controller_column", "designed_gains", "designed_text", "law_name",
           "load_command_line_plugins"]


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


# ---------------------------------------------------------------------- plug-ins
def add_plugins(parser: argparse.ArgumentParser) -> None:
    """Add the global ``-p MODULE``: a module imported first for the laws it registers.

    The option is read before the parser is built (:func:`load_command_line_plugins`), so
    that ``--controller`` and its help know the laws; the parser only lists and checks it.

    Args:
        parser: The program's parser (not a subcommand's: only ``-p`` before the command
            counts).

    """
    from agcctl.plugins import ENTRY_POINT_GROUP, ENVIRONMENT_VARIABLE, SKIP_PREFIX

    parser.add_argument(
        "-p", dest="plugins", action="append", default=[], metavar="MODULE",
        help="import MODULE first, for the RegD laws it registers (repeatable, before the "
        f"command; like {ENVIRONMENT_VARIABLE}=mod1,mod2); -p {SKIP_PREFIX}NAME skips the "
        f"{ENTRY_POINT_GROUP} entry point NAME")


def load_command_line_plugins(argv: Sequence[str] | None) -> list[str]:
    """Load the plug-ins of a command line: entry points, ``AGCCTL_PLUGINS`` and its ``-p``.

    Called by every program that takes a controller (``agcctl``, ``python -m runtime``)
    before it builds its parser (:func:`agcctl.plugins.load_plugins`).

    Args:
        argv: The arguments without the program name (None: ``sys.argv[1:]``).

    Returns:
        The names of the laws the plug-ins registered.

    Raises:
        PluginError: One line naming a module or entry point that cannot be imported.

    """
    from agcctl.plugins import command_line_plugins, load_plugins

    return load_plugins(command_line_plugins(sys.argv[1:] if argv is None else argv))


# ---------------------------------------------------------------------- controllers
GAINS = ("paper", "designed")
"""Choices of ``--gains``: the config's K^D_p, K^D_I, or those designed for the 2-s loop."""


def _registered() -> str:
    """The registered laws' names, comma-separated (read from the registry now)."""
    from agcctl.controllers.registry import LAWS  # the laws: numba, slow to load

    return ", ".join(LAWS)


def law_name(text: str, option: str = "--controller") -> str:
    """Parse a controller name: a law registered when the value is parsed.

    The registry is read now, not when the parser was built, so a law that a plug-in
    registered before the command line was parsed is accepted.

    Args:
        text: The option's value.
        option: The option, for the message.

    Returns:
        ``text``.

    Raises:
        OptionError: ``OPTION: unknown controller 'TEXT'; expected one of lookup, lqr, pjm,
            … (the registered laws)``.

    """
    from agcctl.controllers.registry import LAWS

    if text not in LAWS:
        raise OptionError(f"{option}: unknown controller {text!r}; expected one of "
                          f"{_registered()} (the registered laws)")
    return text


def controller_column(text: str) -> tuple[str, str | None]:
    """Parse ``NAME[=CONFIG]`` of ``agcctl table --controller``: a law and its config.

    Returns:
        ``(name, config)``; config None means the row's.

    Raises:
        OptionError: For an unknown law (:func:`law_name`) or an empty ``CONFIG``.

    """
    name, sep, config = text.partition("=")
    law_name(name)
    if sep and not config.strip():
        raise OptionError(f"--controller {text!r}: expected NAME or NAME=CONFIG (a config "
                          "file or size name)")
    return name, config if sep else None


def add_law_table(parser: argparse.ArgumentParser) -> None:
    """Add ``--fsoc FILE`` and ``--gains paper|designed``: the lookup law's f_SoC and gains."""
    parser.add_argument("--fsoc", metavar="FILE", default=None,
                        help="f_SoC file of the lookup controller (.npz from agcctl train, or "
                        ".csv); default: lookup.fsoc_file of the config, else the trained "
                        "table that ships for the size")
    add_renamed_option(parser, "--table", "--fsoc")
    add_gains(parser, "with their trained f_SoC, ")


def add_gains(parser: argparse.ArgumentParser, table: str = "") -> None:
    """Add ``--gains paper|designed``: the lookup law's K^D_p, K^D_I.

    Args:
        parser: The command's parser.
        table: What comes with the designed gains, for the help text.

    """
    parser.add_argument("--gains", choices=GAINS, default="paper",
                        help="lookup controller: paper = the config's K^D_p, K^D_I (default); "
                        f"designed = the gains designed for the 2-s loop {table}shipped per "
                        "size (docs/training.md)")


def add_controller(parser: argparse.ArgumentParser, default: str = "lookup") -> None:
    """Add ``--controller NAME``, ``--fsoc`` and ``--gains`` (:func:`add_law_table`).

    ``NAME`` is checked against the registry when it is parsed (:func:`law_name`).

    Args:
        parser: The command's parser.
        default: The law without the option.

    """
    parser.add_argument("--controller", metavar="NAME", type=law_name, default=default,
                        help=f"a registered law: {_registered()} (default {default}; "
                        "docs/controllers.md)")
    add_law_table(parser)


def add_controller_columns(parser: argparse.ArgumentParser) -> None:
    """Add the repeatable ``--controller NAME[=CONFIG]`` of the performance table."""
    parser.add_argument("--controller", metavar="NAME[=CONFIG]", type=controller_column,
                        action="append", default=[], dest="controllers",
                        help="add a column: the registered law NAME (" + _registered()
                        + ") with the gains of CONFIG (a config file or size name for the "
                        "row's plant; default the row's config); repeatable")


@dataclass(frozen=True)
class ControllerChoice:
    """The controller a command line chose: its config, law, f_SoC and what it runs, in words.

    Attributes:
        cfg: The configuration it is built from (with ``--gains designed``, the designed
            K^D_p, K^D_I).
        name: The registered law.
        table: Its f_SoC; None means the config's own rule (or a law without one).
        said: Which f_SoC and gains it runs, in words; empty for a law without f_SoC.

    """

    cfg: Config
    name: str
    table: np.ndarray | None
    said: str

    def build(self) -> AgcController:
        """Build the controller (:func:`agcctl.controllers.build_controller`)."""
        from agcctl.controllers import build_controller

        return build_controller(self.cfg, self.name, self.table)

    @property
    def rival(self) -> tuple[Config, str, np.ndarray | None]:
        """``(cfg, name, table)``, as the MPC's regrets take it."""
        return self.cfg, self.name, self.table


def command_line_controller(cfg: Config, name: str, fsoc: str | None, gains: str = "paper"
                            ) -> ControllerChoice:
    """The controller of ``--controller NAME [--fsoc FILE] [--gains G]``.

    The lookup law's f_SoC follows :func:`command_line_table`, or with ``gains =
    "designed"`` :func:`designed_gains`; a file given to another law is read (so a bad file
    is named) and then refused by :func:`agcctl.controllers.build_controller`, which says
    the law has no table.

    Args:
        cfg: Configuration.
        name: A registered law.
        fsoc: The ``--fsoc`` file, or None.
        gains: ``"paper"`` or ``"designed"`` (lookup only).

    Returns:
        The choice; it is built here once, so that what cannot be built is refused now.

    Raises:
        ConfigError: For designed gains of another law, or with ``--fsoc``, or for a size
            that ships none.
        AgcctlError: For an unknown law, or a table given to a law without one.

    """
    from agcctl.controllers.lookup import load_table  # numba, slow to load

    if gains == "designed":
        if name != "lookup" or fsoc is not None:
            raise ConfigError("--gains designed: only for --controller lookup, without --fsoc "
                              "(the designed gains come with their own f_SoC)")
        designed, table, said = designed_gains(cfg)
        choice = ControllerChoice(designed, name, table, said)
    elif name == "lookup":
        choice = ControllerChoice(cfg, name, *command_line_table(cfg, fsoc))
    else:
        choice = ControllerChoice(cfg, name, None if fsoc is None
                                  else load_table(fsoc, cfg.lookup.bins, cfg), "")
    choice.build()
    return choice


def designed_text(cfg: Config) -> str:
    """``gains designed for the 2-s loop, K^D_p = …, K^D_I = …/min`` of ``cfg``'s lookup law."""
    return (f"gains designed for the 2-s loop, K^D_p = {cfg.lookup.kp:g}, K^D_I = "
            f"{cfg.lookup.ki_per_min:g}/min")


def designed_gains(cfg: Config) -> tuple[Config, np.ndarray, str]:
    """The gains designed for the 2-s loop that ship for ``cfg``'s size, with their f_SoC.

    ``data/fsoc/<size>-designed.npz`` is the table ``agcctl table --profile full`` trained at
    the K^D_p and K^D_I it designed (docs/training.md); its compatibility record holds them.

    Returns:
        ``(config with those gains, f_SoC, description)``.

    Raises:
        ConfigError: If none ships for the size, or it was trained for another plant.

    """
    from agcctl.controllers.lookup import SHIPPED_FOLDER, with_lookup_gains
    from agcctl.fsoc_file import check_compatible, read_table_file
    from agcctl.resources import data_dir

    path = data_dir() / SHIPPED_FOLDER / f"{cfg.name}-designed.npz"
    if not path.is_file():
        raise ConfigError(f"--gains designed: no designed gains ship for {cfg.name!r}; "
                          "agcctl table writes them (tables/<size>-designed.npz): pass that "
                          "file with --fsoc and its lookup.kp, lookup.ki_per_min in a config")
    stored = read_table_file(path)
    trained = stored.metadata.get("compatibility", {})
    kp, ki = trained.get("lookup.kp"), trained.get("lookup.ki_per_min")
    if not all(isinstance(v, (int, float)) for v in (kp, ki)):
        raise ConfigError(f"{path}: no lookup.kp and lookup.ki_per_min in its metadata")
    designed = with_lookup_gains(cfg, float(kp), float(ki))
    check_compatible(stored, designed, path)
    return designed, stored.f_soc, (
        f"{designed_text(designed)}, with their trained f_SoC shipped with agcctl "
        f"({path.name}, w_e = {stored.metadata.get('soc_weight', float('nan')):g})")


def command_line_table(cfg: Config, fsoc: str | Path | None) -> tuple[np.ndarray | None, str]:
    """The f_SoC the command line's lookup controller runs, and what it is, in words.

    ``--fsoc FILE`` first, then ``lookup.fsoc_file``; without either, the trained table that
    ships for the config's size (trained by ``agcctl table --profile full``), if it was
    trained for this very plant and law; else the constant ``lookup.constant_gain``. The
    library's :func:`agcctl.controllers.build_controller` keeps the config's own rule
    (``lookup.fsoc_file`` or the constant).

    Args:
        cfg: Configuration.
        fsoc: The ``--fsoc`` file, or None.

    Returns:
        ``(table, description)``; table None means the config's own rule.

    Raises:
        ConfigError: If ``fsoc`` cannot be used (see
            :func:`agcctl.controllers.lookup.load_table`).

    """
    from agcctl.controllers.lookup import load_table, shipped_table_path
    from agcctl.fsoc_file import check_compatible, read_table_file
    from agcctl.timebase import SECONDS_PER_DAY

    if fsoc is not None:
        return load_table(fsoc, cfg.lookup.bins, cfg), f"f_SoC from {fsoc}"
    if cfg.lookup.fsoc_file:
        return None, f"f_SoC from lookup.fsoc_file = {cfg.lookup.fsoc_file}"
    constant = f"constant f_SoC = lookup.constant_gain = {cfg.lookup.constant_gain:g} MW/MWh"
    path = shipped_table_path(cfg)
    if not path.is_file():
        return None, f"{constant} (no trained table ships for {cfg.name!r})"
    stored = read_table_file(path)
    try:
        check_compatible(stored, cfg, path)
    except ConfigError:
        return None, (f"{constant} (the table shipped for {cfg.name!r} was trained for "
                      "another plant or law)")
    meta = stored.metadata or {}
    days = meta.get("data", {}).get("ticks", 0) * cfg.simulation.dt_s / SECONDS_PER_DAY
    return stored.f_soc, (f"trained f_SoC shipped with agcctl ({path.name}: "
                          f"{days:g} training days of {meta.get('data', {}).get('source', '?')},"
                          f" w_e = {meta.get('soc_weight', float('nan')):g})")
