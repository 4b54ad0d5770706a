"""The generated docs are current (as test_param_schema checks config/*.yaml): docs/parameters.md
against the parameter definitions, the `hrpqp` reference against the parser, every measured table
against the committed JSON it names, which must say what produced it; the README stays short and
every relative link of the README and the docs pages resolves, anchors included."""

import json
import re
import subprocess
from pathlib import Path

import pytest

from hrp_qp_control.cli import docs, json_output
from hrp_qp_control.experiments.report import measured_tables as mt

REPO = Path(__file__).resolve().parents[1]
PAGES = [REPO / "README.md", REPO / "CHANGELOG.md", *sorted((REPO / "docs").glob("*.md"))]


def test_every_generated_page_is_current():
    stale = [p.relative_to(REPO).as_posix() for p, text in docs.generated().items() if p.read_text() != text]
    assert not stale, f"{stale} differ from what they are generated from: run make docs"


def test_the_parameters_page_names_every_parameter_of_every_node():
    page = (REPO / "docs" / "parameters.md").read_text()
    for node, schemas in docs.node_schemas().items():
        assert f"## {node}" in page
        missing = [p.name for s in schemas for p in s.params if f"| `{p.name}` |" not in page]
        assert not missing, (node, missing)


def test_each_argument_is_written_as_the_usage_line_spells_it():
    from hrp_qp_control.cli import COMMANDS, build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    for name in COMMANDS:
        parser = sub.choices[name]
        usage = " ".join(parser.format_usage().split())
        for action in parser._actions:
            if action.option_strings and action.dest != "help":
                spelled = docs._argument(action).split(", ")[-1].strip("`").removesuffix(" ...")
                assert spelled.split(" ")[0] in usage, (name, spelled, usage)


@pytest.mark.parametrize("name", sorted(mt.TABLES))
def test_every_measured_json_names_its_commit_and_command(name):
    for rel in mt.TABLES[name].files:
        data = json.loads((REPO / rel).read_text())
        p = data["provenance"]
        assert re.fullmatch(r"[0-9a-f]{40}", p["commit"]), (rel, p)
        assert p["command"].startswith("hrpqp "), (rel, p)
        robots = [
            data.get("robot"),
            data.get("settings", {}).get("robot"),
            *(r.get("robot") for r in data.get("runs", [])),
        ]
        absolute = [r["file"] for r in robots if r and r["file"].startswith("/")]
        assert not absolute, (rel, absolute)  # relative to the repository: no machine's paths


def test_a_measurement_that_does_not_say_what_produced_it_is_refused():
    with pytest.raises(mt.ProvenanceError, match="no provenance"):
        mt.provenance_line("docs/data/x.json", {"ours": {}})
    with pytest.raises(mt.ProvenanceError):
        mt.provenance_line("docs/data/x.json", {"provenance": {"command": "hrpqp bench", "commit": None}})
    with pytest.raises(KeyError, match="no_such_table"):
        mt.update_page("<!-- measured:no_such_table -->\nold\n<!-- /measured:no_such_table -->\n")


def test_a_block_is_rewritten_between_its_markers_and_nothing_else(tmp_path, monkeypatch):
    data = {"provenance": {"command": "hrpqp simulate stand", "commit": "a" * 40, "modified": ["setup.py"]}, "x": 3}
    (tmp_path / "m.json").write_text(json.dumps(data))
    monkeypatch.setattr(mt, "REPO", tmp_path)
    tables = {"t": mt.Table(("m.json",), lambda ds: f"x is {ds[0]['x']}")}
    page = "before\n<!-- measured:t -->\nstale\n<!-- /measured:t -->\nafter\n"
    out = mt.update_page(page, tables)
    assert out.startswith("before\n<!-- measured:t -->\nMeasured by `hrpqp simulate stand` at commit aaaaaaa")
    assert "local changes to setup.py" in out and "x is 3\n<!-- /measured:t -->\nafter\n" in out
    assert mt.update_page(out, tables) == out


def test_a_json_output_starts_with_its_provenance(tmp_path, monkeypatch):
    monkeypatch.setattr(json_output, "_command_line", ["simulate", "stand", "--json", "out.json"])  # as main sets it
    json_output.write_json({"fell": False}, str(tmp_path / "out.json"))
    out = json.loads((tmp_path / "out.json").read_text())
    assert list(out) == ["provenance", "fell"]
    p = out["provenance"]
    assert p["command"] == "hrpqp simulate stand --json out.json"
    head = subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"], capture_output=True, text=True)
    if head.returncode != 0:
        pytest.skip("not a git checkout: the commit is null")
    assert p["commit"] == head.stdout.strip() and isinstance(p["modified"], list)
    assert all((REPO / f).exists() for f in p["modified"])  # whole paths, not cut


def test_the_readme_is_short():
    lines = (REPO / "README.md").read_text().count("\n")
    assert lines < 250, lines


def _anchors(page: Path) -> set[str]:
    """GitHub's heading anchors: lower case, punctuation but - and _ dropped, spaces to -."""
    heads = re.findall(r"^#+ (.+)$", page.read_text(), re.M)
    return {re.sub(r"[^\w\- ]", "", h.strip().lower()).replace(" ", "-") for h in heads}


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.relative_to(REPO).as_posix())
def test_every_relative_link_resolves(page):
    text = re.sub(r"```.*?```", "", page.read_text(), flags=re.S)
    broken = []
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if re.match(r"[a-z]+://", target):
            continue
        path, _, anchor = target.partition("#")
        dest = (page.parent / path).resolve() if path else page
        if not dest.exists() or (anchor and dest.suffix == ".md" and anchor not in _anchors(dest)):
            broken.append(target)
    assert not broken, broken
