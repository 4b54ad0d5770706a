"""Project files that must agree: one version string (package.xml's) and the design-note
citations of the code pointing at sections docs/architecture.md has."""

import re
from pathlib import Path

import hrp_qp_control

REPO = Path(__file__).resolve().parents[1]


def _package_xml_version() -> str:
    return re.search(r"<version>([^<]+)</version>", (REPO / "package.xml").read_text()).group(1)


def test_one_version_string():
    version = _package_xml_version()
    assert hrp_qp_control.__version__ == version
    assert not re.search(r"version\s*=\s*[\"']\d", (REPO / "setup.py").read_text())  # read, not repeated
    released = re.findall(r"^## \[(\d[^\]]*)\]", (REPO / "CHANGELOG.md").read_text(), re.M)
    assert released and released[0] == version, released


def test_architecture_citations_name_existing_sections():
    sections = set(re.findall(r"^## (\d+)\. ", (REPO / "docs" / "architecture.md").read_text(), re.M))
    cited, outside = {}, []
    for package in ("hrp_qp_control", "sim_bridge", "test", "examples"):
        for path in (REPO / package).rglob("*.py"):
            text = path.read_text()
            for n in re.findall(r"docs/architecture\.md\s+section\s+(\d+)", text):
                cited.setdefault(n, []).append(path.relative_to(REPO).as_posix())
            if "DESIGN" + ".md" in text:
                outside.append(path.relative_to(REPO).as_posix())  # a file the project does not have
    assert cited, "no citation found: the pattern is stale"
    assert not {n: paths for n, paths in cited.items() if n not in sections}
    assert not outside
