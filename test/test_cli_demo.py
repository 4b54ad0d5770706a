"""`hrpqp demo` hands reproduce a namespace with every reproduce option (the demo broke once on
`args.margin`, an option reproduce gained after demo was written)."""

import argparse

import pytest

from hrp_qp_control.cli import demo, reproduce

pytestmark = pytest.mark.unit


def test_demo_runs_reproduce_quick_with_every_option(monkeypatch):
    seen = {}
    monkeypatch.setattr(reproduce, "run", lambda args: seen.setdefault("args", args) and 0)
    parser = argparse.ArgumentParser()
    demo.add_arguments(parser)
    demo.run(parser.parse_args(["--out", "somewhere", "--jobs", "1"]))
    full = argparse.ArgumentParser()
    reproduce.add_arguments(full)
    expected = vars(full.parse_args([]))
    got = vars(seen["args"])
    assert set(expected) <= set(got)
    assert got["quick"] is True and got["out"] == "somewhere" and got["jobs"] == 1
    assert got["setup"] == reproduce.DEFAULT_SETUP and got["margin"] is None and got["duration"] is None
