"""The shape every ``svmpc`` verb shares: ``svmpc VERB [SYSTEM | --scenario F] [OPTIONS]``.

A verb is a :class:`SystemGroup`.  Its sub-commands are named after scenario
*kinds*: ``planar`` and ``arm`` are hidden and reached only through
``--scenario F``, which reads F's tables to pick the kind (:func:`scenario_kind`)
and runs that kind's command with ``--scenario F``.  A shipped scenario's name
(:mod:`svmpc.scenarios.shipped`, e.g. ``svmpc study dubins``) is the same as
``--scenario`` with its file (``dubins``: the paper's car, planar; ``kuka``: the paper's
iiwa, an arm, checked whole; ``kuka-paper``: the paper's end-effector-only setting).

Shape errors are click usage errors: one line, exit status 2 (svmpc.cli.app).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Optional

from typer._click.exceptions import UsageError
from typer.core import TyperGroup

KINDS = {  # kind -> what the file looks like (its identifying table)
    "planar": "a planar scenario ([system] table)",
    "arm": "an arm scenario ([robot] table)",
}
REMOVED = {  # old spelling -> its hint (pre-1.0: no compatibility layer, one line and exit 2)
    "arm": "'svmpc arm --scenario F' is now 'svmpc study --scenario F'",
    "robustness": "'svmpc robustness --scenario F' is now 'svmpc compare --scenario F --robust'",
}
ALIASES = {  # svmpc dubins | kuka: the paper's Table I | Figure 2, i.e. svmpc study dubins | kuka
    "dubins": ("study", "dubins"),
    "kuka": ("study", "kuka"),
}
REMOVED_OPTIONS = {("compare", "--arm"): "'svmpc compare --arm' is now 'svmpc compare kuka'"}


def scenario_kind(path: str | Path) -> str:
    """The kind of a scenario file, from its top-level tables (ConfigError if none fits)."""
    from svmpc.config.input_files import check_path_argument
    from svmpc.config.toml_fields import read_toml
    from svmpc.errors import ConfigError
    from svmpc.scenarios.scenario_kinds import file_kind

    return file_kind(read_toml(check_path_argument(path, "--scenario", ConfigError)), f"--scenario {path}")


def _split_scenario(args: list[str]) -> tuple[Optional[str], list[str]]:
    """``--scenario F`` (or ``--scenario=F``) taken out of ``args``: (F or None, the other arguments)."""
    for i, token in enumerate(args):
        if token == "--scenario":
            return (args[i + 1] if i + 1 < len(args) else ""), args[:i] + args[i + 2:]
        if token.startswith("--scenario="):
            return token.split("=", 1)[1], args[:i] + args[i + 1:]
    return None, args


class SystemGroup(TyperGroup):
    """A verb: a built-in system as positional, or ``--scenario F`` routed by F's kind."""

    def kinds(self) -> list[str]:
        """The scenario kinds this verb runs (those of its sub-commands)."""
        return [kind for kind in KINDS if kind in self.commands]

    def systems(self) -> list[str]:
        """The names this verb takes as its positional: the shipped scenarios of its kinds."""
        from svmpc.scenarios.shipped import shipped_kind, shipped_names

        return [name for name in shipped_names() if shipped_kind(name) in self.commands]

    def _choices(self) -> str:
        systems = " | ".join(self.systems())
        return f"a scenario name ({systems}) or --scenario F" if systems else "--scenario F"

    def _accepts(self, escape: bool = False) -> str:
        """What --scenario takes here, e.g. 'a planar scenario ([system] table) or an arm scenario (...)'."""
        text = " or ".join(KINDS[kind] for kind in self.kinds())
        return text.replace("[", "\\[") if escape else text

    def format_help(self, ctx: Any, formatter: Any) -> None:
        base = self.help or ""
        self.help = (f"{base}\n\n--scenario F: {self._accepts(escape=True)}; '{ctx.command_path} --scenario F --help' "
                     f"shows the options for F.")
        try:
            super().format_help(ctx, formatter)
        finally:
            self.help = base

    def collect_usage_pieces(self, ctx: Any) -> list[str]:
        systems = "|".join(self.systems())
        return [f"[{systems} | --scenario F]" if systems else "--scenario F", "[OPTIONS]"]

    def parse_args(self, ctx: Any, args: list[str]) -> list[str]:
        if not ctx.resilient_parsing and args[:1] != ["--help"]:
            args = self._route(ctx, list(args))
        return super().parse_args(ctx, args)

    def _route(self, ctx: Any, args: list[str]) -> list[str]:
        verb = ctx.command_path
        for (name, option), hint in REMOVED_OPTIONS.items():
            if ctx.info_name == name and option in args:
                ctx.fail(hint)
        if args and not args[0].startswith("-") and args[0] in self.systems() and args[0] not in self.commands:
            from svmpc.scenarios.shipped import shipped_path  # svmpc VERB dubins: --scenario <its file>

            given, _ = _split_scenario(args[1:])
            if given is not None:
                ctx.fail(f"give either the scenario '{args[0]}' or --scenario F, not both")
            args = ["--scenario", str(shipped_path(args[0])), *args[1:]]
        if args and not args[0].startswith("-"):  # svmpc VERB NAME: every sub-command is a hidden kind
            ctx.fail(self._unknown(verb, args[0]))
        scenario, rest = _split_scenario(args)
        if scenario is None:
            ctx.fail(f"give {self._choices()}")
        if not scenario:
            ctx.fail("--scenario needs a scenario file")
        if rest and rest[0] in self.systems():
            ctx.fail(f"give either the system '{rest[0]}' or --scenario F, not both")
        kind = scenario_kind(scenario)
        if kind not in self.kinds():
            ctx.fail(f"{scenario} is {KINDS[kind]}; '{verb}' takes {self._accepts()}")
        ctx.meta["svmpc.scenario"] = scenario
        return [kind, "--scenario", scenario, *rest]

    def _unknown(self, verb: str, name: str) -> str:
        from svmpc.systems.builtin_systems import BUILTIN_SYSTEMS

        if name in BUILTIN_SYSTEMS:
            return (f"'{name}' is a built-in system with no shipped scenario: give a scenario file naming it, "
                    f"e.g. '{verb} --scenario examples/{name}.toml'")
        return f"unknown system '{name}' for '{verb}': give {self._choices()}"

    def resolve_command(self, ctx: Any, args: list[str]) -> tuple[Optional[str], Any, list[str]]:
        scenario = ctx.meta.get("svmpc.scenario")
        if scenario is not None and args and args[0] in self.kinds():  # routed: 'svmpc study --scenario F'
            return f"--scenario {scenario}", self.commands[args[0]], args[1:]
        return super().resolve_command(ctx, args)


class RootGroup(TyperGroup):
    """``svmpc``: aliases of a verb and a name (:data:`ALIASES`); removed commands answer with their new
    spelling (one line, exit 2)."""

    def resolve_command(self, ctx: Any, args: list[str]) -> tuple[Optional[str], Any, list[str]]:
        if args and args[0] in ALIASES:
            args = [*ALIASES[args[0]], *args[1:]]
        if args and args[0] in REMOVED and args[0] not in self.commands:
            raise UsageError(REMOVED[args[0]], ctx)
        return super().resolve_command(ctx, args)
