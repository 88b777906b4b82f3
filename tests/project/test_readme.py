"""The README and the parameter reference it links (docs/parameters.md) match the code."""

import re
from pathlib import Path

from flexride_ros.cli.commands import build_parser
from flexride_ros.config.node_params import NODE_PARAMS
from flexride_ros.solver.params import SOLVER_KEYS

ROOT = Path(__file__).resolve().parents[2]
README = (ROOT / "README.md").read_text(encoding="utf-8")
PARAMETERS_DOC = ROOT / "docs" / "parameters.md"
PARAMETERS = PARAMETERS_DOC.read_text(encoding="utf-8")


def _table_names(text: str) -> set[str]:
    """Names in the first column of the Markdown tables (``| `name` | ...``)."""
    return set(re.findall(r"^\| `([a-z_][a-z0-9_.]*)` \|", text, flags=re.M))


def test_every_parameter_is_documented():
    """Every solver key and node parameter has a row of its own in docs/parameters.md."""
    rows = _table_names(PARAMETERS)
    missing = [k.name for k in SOLVER_KEYS if k.name not in rows]
    missing += [p.name for p in NODE_PARAMS if p.name not in rows]
    assert not missing, f"{PARAMETERS_DOC.name} lacks parameters: {missing}"


def test_documented_parameters_exist():
    known = {k.name for k in SOLVER_KEYS} | {p.name for p in NODE_PARAMS}
    stale = sorted(_table_names(PARAMETERS) - known)
    assert not stale, f"{PARAMETERS_DOC.name} documents unknown parameters: {stale}"


def test_readme_links_the_parameter_reference():
    assert "(docs/parameters.md)" in README and "(docs/stepping.md)" in README
    assert (ROOT / "docs" / "stepping.md").is_file()


def test_parameters_named_in_the_readme_exist():
    """Parameter-like names the README shows as `-p NAME:=` or in a table row are real."""
    known = {k.name for k in SOLVER_KEYS} | {p.name for p in NODE_PARAMS}
    given = set(re.findall(r"-p ([a-z_][a-z0-9_.]*):=", README))
    # the topic table's rows are topics, not parameters: keep names with a dot or a known key
    given |= {n for n in _table_names(README) if "." in n or n in known}
    stale = sorted(n for n in given if n not in known)
    assert not stale, f"README names unknown parameters: {stale}"


def test_every_cli_command_is_in_the_readme():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    missing = [
        name
        for name in sub.choices
        if f"flexride {name}" not in README and f"`{name}`" not in README
    ]
    assert not missing, f"README lacks CLI commands: {missing}"


def test_placeholders_filled_and_quickstart_present():
    for text in (README, PARAMETERS):
        assert (
            "PARAMETER_TABLES" not in text
            and "BENCH_FIGURES" not in text
            and "TOPIC_ROWS" not in text
        )
    assert "make run" in README and "make test" in README


def test_readme_order():
    """What it is, the two commands, the CLI tour, viewing, ROS, the model, then reference."""
    heads = [h for h in re.findall(r"^## (.+)$", README, flags=re.M)]
    want = [
        "Two commands",
        "A CLI tour",
        "Viewing runs",
        "The ROS way",
        "The model and its assumptions",
        "Reference",
    ]
    assert [h for h in heads if h in want] == want, heads
    assert "no tyres and no unsprung mass" in README.lower()


def test_parameter_tables_are_the_code_s():
    """docs/parameters.md holds each table exactly as the code generates it (names, types,
    defaults, units, dynamic flags, ranges and descriptions), so no row can go stale."""
    from flexride_ros.config.node_params import markdown_table, solver_markdown_table

    doc = (Path(__file__).resolve().parents[2] / "docs" / "parameters.md").read_text(
        encoding="utf-8"
    )
    for what, table in [
        ("solver keys", solver_markdown_table()),
        ("sim node", markdown_table("sim")),
        ("road node", markdown_table("road")),
        ("skyhook node", markdown_table("skyhook")),
    ]:
        stale = [row for row in table.splitlines() if row not in doc.splitlines()]
        assert table in doc, (
            f"docs/parameters.md: the {what} table differs from the code's; regenerate it with "
            f"flexride_ros.config.node_params.markdown_table / solver_markdown_table",
            stale[:3],
        )
