"""``grindcell report --quick`` runs end to end, in parts, and writes a report with a row per algorithm."""

import argparse
import re

from policy import report_cli
from policy.report import LABELS, T5_ALGOS, T7_ALGOS


def table_rows(text: str, heading: str) -> list[str]:
    """Names in the first column of the first Markdown table after ``heading``."""
    part = text.split(heading, 1)[1]
    lines = part[part.index("\n|") + 1 :].splitlines()
    rows = []
    for line in lines[2:]:
        if not line.startswith("|"):
            break
        rows.append(line.split("|")[1].strip())
    return rows


def test_report_quick_writes_tables_with_a_row_per_algorithm(tmp_path, capsys):
    parser = argparse.ArgumentParser(prog="grindcell")
    report_cli.register(parser.add_subparsers(dest="command", required=True))
    argv = ["report", "--quick", "--out", str(tmp_path), "--runs", str(tmp_path / "runs"), "--no-progress"]
    first = parser.parse_args([*argv, "--max-jobs", "1", "--workers", "1"])  # a first part: one job
    assert first.func(first) == 0
    assert "report: 1 of 16 jobs finished; the same command runs the rest" in capsys.readouterr().out
    assert not (tmp_path / "report.md").exists()
    args = parser.parse_args(argv)
    assert args.func(args) == 0
    printed = capsys.readouterr().out
    assert f"report: {tmp_path / 'report.md'}" in printed and "16 jobs, 1 finished earlier, 15 to run" in printed
    text = (tmp_path / "report.md").read_text()
    assert table_rows(text, "## Table 5 analogue") == [LABELS[a] for a in T5_ALGOS]
    assert table_rows(text, "## Table 7 analogue") == [LABELS[a] for a in T7_ALGOS]
    assert table_rows(text, "## Train-task vs test-task gap") == [LABELS[a] for a in T7_ALGOS]
    assert table_rows(text, "## Training budget per decision maker") == [LABELS[a] for a in T7_ALGOS]
    assert "| MAML-PPO-BE | 320 | 320 | 960,000 |" in text and "| FLC | no training |" in text
    assert "Wall time: the 16 jobs took" in text and "1 of them had finished in earlier runs (parts)" in text
    assert not re.search(r"\bnan\b", text, re.IGNORECASE)
    for png in ["table5_curves.png", "adaptation_curves.png", *(f"deviation_{a}.png" for a in T7_ALGOS)]:
        assert (tmp_path / png).stat().st_size > 1000
    assert "--quick" in text and "## Beside the paper" in text and "357 of 360" in text
    assert "IF allowance is very large AND rate is high THEN level 4" in text
    assert (tmp_path / "results.json").is_file()
    assert any((tmp_path / "runs").rglob("checkpoint.pt")) and any((tmp_path / "runs").rglob("model.zip"))
    rerender = parser.parse_args(["report", "--render-only", "--out", str(tmp_path)])
    assert rerender.func(rerender) == 0
    assert (tmp_path / "report.md").read_text() == text
