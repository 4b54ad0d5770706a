"""docs/margin.md's tables, generated from the committed results so that none can go stale.

The page keeps its prose by hand; each table sits between `<!-- BEGIN generated: NAME -->` and
`<!-- END generated: NAME -->` and is rewritten from docs/margin.json (`hrpqp margin --json`),
docs/reproduce.json (`hrpqp reproduce`'s summary.json) and docs/sweep.json (`hrpqp sweep`):

    python -m hrp_qp_control.experiments.report.margin_doc [docs/margin.md]

A test fails when a table differs from what the files give.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

from . import margin as mg
from . import report_md

DOCS = Path(__file__).resolve().parents[3] / "docs"
BLOCK = re.compile(r"(<!-- BEGIN generated: (\w+) -->\n)(.*?)(<!-- END generated: \2 -->)", re.S)
HEADLINE = "table2_fd"


def _load(name: str, docs: Path) -> dict | None:
    path = docs / name
    return json.loads(path.read_text()) if path.exists() else None


def _provenance(p: dict | None) -> str:
    if not p:
        return "(not recorded)"
    parts = [
        f"`{p['command']}`",
        f"commit {str(p.get('commit'))[:10]}" + (" (uncommitted changes)" if p.get("dirty") else ""),
    ]
    if p.get("wall_s") is not None:
        parts.append(f"{p['wall_s'] / 3600:.2f} h wall, {p['runs_executed']} runs executed, {p['runs_shared']} shared")
    return ", ".join(parts)


def margin_provenance(src: dict) -> str:
    m = src["margin"]
    p = m.get("provenance") or {}
    lines = [f"- combined by {_provenance(p)}"]
    lines += [f"- {_provenance(s)}" for s in p.get("sources") or []]
    return "\n".join(lines)


def margin_predictions(src: dict) -> str:
    m = src["margin"]
    rows = ["| set-up | mode | velocity | predicted limit (min over seeds) | per seed | limiting mode's joints |"]
    rows.append("|---|---|---|---|---|---|")
    for u, by_mode in m["predicted_lambda_limit"].items():
        for mode, p in by_mode.items():
            seeds = ", ".join("stable" if x is None else f"{x:g}" for x in p["by_seed"])
            d = p["dominant_joints"]
            joints = ", ".join(d["joints"]) if isinstance(d, dict) else ", ".join(d)
            shared = d.get("modes_at_the_limit", 1) if isinstance(d, dict) else 1
            if shared > 1:
                joints += f" (one of {shared} modes at the same limit)"
            rows.append(f"| {u} | {mode} | {p['velocity']} | {mg.show_prediction(p)} | {seeds} | {joints} |")
    return "\n".join(rows)


def margin_verdicts(src: dict) -> str:
    m = src["margin"]
    lines = []
    for u in m["setups"]:
        for w in m["anti_windups"]:
            ours, verdict = mg.margin_verdict(m, u, w)
            if not verdict.startswith("not run"):
                lines.append(f"- {ours}: **{verdict}**")
    return "\n".join(lines)


def _transfer_rows(runs) -> list[str]:
    rows = [
        "| mode | fell | left sole gap in com_over_left: mean | p99 | 0.5 s peak (ends at) | QP / measured mean | "
        "whole-run mean gap, left sole |",
        "|---|---|---|---|---|---|---|",
    ]
    for s in runs:
        if s["scenario"] != "lifting_feet":
            continue
        g = report_md._transfer(s)
        whole = (s.get("normal_force_gap_mean_N") or {}).get("left")
        if not g:
            rows.append(f"| {s['mode']} | {'yes' if s['fell'] else 'no'} | - | - | - | - | {whole:.0f} N |")
            continue
        rows.append(
            f"| {s['mode']} | {'yes' if s['fell'] else 'no'} | {g['mean_N']:.0f} N | {g['p99_N']:.0f} N | "
            f"{g['peak_avg_N']:.0f} N ({g['peak_avg_end_s']:.1f} s) | {g['expected_mean_N']:.0f} / "
            f"{g['measured_mean_N']:.0f} N | {whole:.0f} N |"
        )
    return rows


def reproduce_transfer(src: dict) -> str:
    return "\n".join(_transfer_rows(src["reproduce"]["runs"]))


def reproduce_runs(src: dict) -> str:
    return report_md.runs_table(src["reproduce"]["runs"])


def reproduce_claims(src: dict) -> str:
    r = src["reproduce"]
    return report_md.claims_table(r["runs"], src["margin"], r["settings"]["setup"])


def reproduce_provenance(src: dict) -> str:
    s = src["reproduce"]["settings"]
    return f"- {_provenance(s.get('provenance'))}; set-up {s['setup']}, anti-windup {s.get('anti_windup')}"


def sweep_table(src: dict) -> str:
    sw = src["sweep"]
    lines = [f"- {_provenance(sw.get('provenance'))}", "", report_md.sweep_table(sw)]
    windup = report_md.sweep_windup(sw)
    return "\n".join(lines + (["", windup] if windup else []))


GENERATORS = {
    "margin_provenance": margin_provenance,
    "margin_table": lambda src: mg.margin_table(src["margin"]),
    "margin_rates": lambda src: mg.rate_table(src["margin"]),
    "margin_comparison": lambda src: mg.comparison_table(src["margin"]),
    "margin_crossed": lambda src: mg.crossed_table(src["margin"], HEADLINE) or "(no crossed modes in docs/margin.json)",
    "margin_predictions": margin_predictions,
    "margin_verdicts": margin_verdicts,
    "reproduce_provenance": reproduce_provenance,
    "reproduce_runs": reproduce_runs,
    "reproduce_claims": reproduce_claims,
    "reproduce_transfer": reproduce_transfer,
    "sweep_table": sweep_table,
}


def render(text: str, docs: Path = DOCS) -> str:
    """`text` with every generated block rewritten from the JSON files in `docs`."""
    src = {
        "margin": _load("margin.json", docs),
        "reproduce": _load("reproduce.json", docs),
        "sweep": _load("sweep.json", docs),
    }

    def block(match):
        name = match.group(2)
        if name not in GENERATORS:
            raise KeyError(f"unknown generated block '{name}' (known: {', '.join(GENERATORS)})")
        return f"{match.group(1)}{GENERATORS[name](src)}\n{match.group(4)}"

    return BLOCK.sub(block, text)


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    path = Path(args[0]) if args else DOCS / "margin.md"
    path.write_text(render(path.read_text(), path.parent))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
