"""`make docs`: the generated parts of docs/, from the code and the committed measurements.

python -m hrp_qp_control.cli.docs            # rewrite them
python -m hrp_qp_control.cli.docs --check    # rewrite nothing; exit 1 naming each stale page

- docs/parameters.md: every node's parameters, from their definitions (params/parameters_page.py);
- docs/commands.md, its `hrpqp` reference: every command and option, from the command line's parser;
- every `<!-- measured:NAME -->` table of the docs pages, from the committed JSON it names, with the
  commit and the command that produced it (experiments/report/measured_tables.py).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
REFERENCE = re.compile(r"(<!-- generated:hrpqp-reference -->\n)(.*?)(<!-- /generated:hrpqp-reference -->)", re.S)


def node_schemas() -> dict:
    """executable -> the definitions of its parameters (its params file's first)."""
    from sim_bridge.param_defs import SIM_BRIDGE_PARAMS

    from hrp_qp_control.params.controller import CONTROLLER_NODE_PARAMS, CONTROLLER_PARAMS
    from hrp_qp_control.params.task_manager import TASK_MANAGER_PARAMS

    return {
        "sim_bridge": (SIM_BRIDGE_PARAMS,),
        "controller": (CONTROLLER_PARAMS, CONTROLLER_NODE_PARAMS),
        "task_manager": (TASK_MANAGER_PARAMS,),
    }


def command_reference() -> str:
    """Markdown: each `hrpqp` command (and sub-command) with every argument and its help."""
    from . import COMMANDS, build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    lines: list[str] = []
    for name in COMMANDS:
        _describe(f"hrpqp {name}", sub.choices[name], COMMANDS[name][1], lines)
    return "\n".join(lines).rstrip() + "\n"


def _describe(prog: str, parser: argparse.ArgumentParser, summary: str, lines: list[str]) -> None:
    usage = " ".join(parser.format_usage().split()).removeprefix("usage: ").replace(" [-h]", "")  # one line
    lines += [f"### `{prog}`", "", summary + ".", "", f"`{usage}`", ""]
    rows: list[tuple[str, str]] = []
    nested: list[tuple[str, argparse.ArgumentParser, str]] = []
    for action in parser._actions:
        if isinstance(action, argparse._HelpAction):
            continue
        if isinstance(action, argparse._SubParsersAction):
            helps = {c.dest: c.help or "" for c in action._choices_actions}
            nested += [(f"{prog} {n}", p, helps.get(n, "")) for n, p in action.choices.items()]
            continue
        shown = parser._get_formatter()._expand_help(action) if action.help else ""  # %(default)s, %% as --help
        rows.append((_argument(action), shown.replace("|", "\\|")))
    if rows:
        lines += ["| argument | what it does |", "|---|---|", *(f"| {a} | {h} |" for a, h in rows), ""]
    for child_prog, child, child_summary in nested:
        _describe(child_prog, child, child_summary, lines)


def _argument(action: argparse.Action) -> str:
    """The argument as the usage line spells it: `name`, `{a,b}`, `--option VALUE`, `-t, --flag`."""
    if isinstance(action.metavar, tuple):
        value = " ".join(action.metavar)
    elif action.metavar is not None:
        value = str(action.metavar)
    elif action.choices:
        value = "{" + ",".join(map(str, action.choices)) + "}"
    else:
        value = action.dest if not action.option_strings else action.dest.upper()
    if not action.option_strings:
        return f"`{value}`" + (" ..." if action.nargs in ("+", "*") else "")
    if action.nargs == 0:
        return ", ".join(f"`{o}`" for o in action.option_strings)
    value += " ..." if action.nargs in ("+", "*") else ""
    return ", ".join(f"`{o} {value}`" for o in action.option_strings)


def generated() -> dict[Path, str]:
    """Every generated file's path -> the text it must have."""
    from hrp_qp_control.experiments.report import measured_tables
    from hrp_qp_control.params import parameters_page

    out = {REPO / "docs" / "parameters.md": parameters_page.render(node_schemas())}
    for page in measured_tables.pages():
        if page.name == "parameters.md":
            continue
        text = measured_tables.update_page(page.read_text())
        if page.name == "commands.md":
            text = REFERENCE.sub(lambda m: m.group(1) + command_reference() + m.group(3), text)
        out[page] = text
    return out


def main(argv: list[str] | None = None) -> int:
    check = "--check" in (sys.argv[1:] if argv is None else argv)
    from hrp_qp_control.experiments.report.measured_tables import ProvenanceError

    try:
        pages = generated()
    except (OSError, ProvenanceError, KeyError, json.JSONDecodeError) as e:  # a measurement missing or unnamed
        print(f"make docs: {e}", file=sys.stderr)
        return 2
    stale = []
    for path, text in pages.items():
        if path.exists() and path.read_text() == text:
            continue
        stale.append(path.relative_to(REPO).as_posix())
        if not check:
            path.write_text(text)
    if check and stale:
        print(f"stale: {', '.join(stale)}: run make docs", file=sys.stderr)
        return 1
    print("\n".join(f"wrote {p}" for p in stale) if stale else "docs/ up to date")
    return 0


if __name__ == "__main__":
    sys.exit(main())
