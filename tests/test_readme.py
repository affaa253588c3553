"""README's Quick start is what CI runs, and its axis table is the code's."""

from __future__ import annotations

import re

from tests.conftest import REPO
from tracker.body import axis_table_markdown


def _quick_start() -> list[str]:
    text = (REPO / "README.md").read_text()
    assert text.startswith("# voxbench\n\n## Quick start")
    block = re.search(r"## Quick start\s+```bash\n(.*?)```", text, re.S).group(1)
    return [line for line in block.splitlines() if line.strip()]


def test_quick_start_is_two_commands_and_ci_runs_the_test_one():
    install_and_run, install_and_test = _quick_start()
    assert install_and_run.startswith("pip install") and "voxbench run" in install_and_run
    assert "pytest" in install_and_test
    ci = (REPO / ".ci" / "run").read_text().splitlines()
    assert install_and_test in [line.strip() for line in ci]


def test_readme_axis_table_is_generated_from_the_code():
    assert axis_table_markdown() in (REPO / "README.md").read_text()


def test_readme_scenario_keys_are_the_dataclasses():
    from bench.reference import reference_markdown
    text = (REPO / "README.md").read_text()
    block = text.split("<!-- reference:start -->\n", 1)[1].split("<!-- reference:end -->", 1)[0]
    assert block.strip() == reference_markdown().strip()
