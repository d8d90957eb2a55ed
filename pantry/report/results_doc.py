"""Tables of docs/results.md (and README.md) copied from the REPORT.md of a profile's run.

    python -m pantry.report.results_doc docs/results.md README.md --report paper=runs/paper/report/REPORT.md
    python -m pantry.report.results_doc docs/results.md --report paper=... --check   # exit 1 if stale

A generated table sits between two HTML comments, which Markdown viewers do not show:

    <!-- from-report paper "Test accuracy beside the paper (section 4.2, figure 6)" columns="model,min,mean,max" -->
    | model | min | mean | max |
    ...
    <!-- end from-report -->

The opening comment names the profile, the REPORT.md heading the table sits under (the
nearest `##` or `###` heading, word for word), and optionally `columns=` (which columns,
in which order; all by default), `where="policy=masked,objects=5"` (rows whose cells are
exactly those) and `table=K` (the K-th table under that heading, from 0). The cells are
REPORT.md's own text, so a figure in the docs is the one the report printed. Blocks of a
profile no `--report` names are left as they are.
"""

from __future__ import annotations

import argparse
import re
import shlex
import sys
from dataclasses import dataclass
from pathlib import Path

from pantry.atomic import write_bytes
from pantry.errors import PantryError

# A block opens with a comment on a line of its own (a mention inside a sentence is not one)
BLOCK = re.compile(
    r"^(<!-- from-report (?P<spec>[^\n]*?) -->\n)(?P<body>.*?)^(<!-- end from-report -->)$", re.S | re.M
)
HEADING = re.compile(r"^#{2,3} (.+?)\s*$")


@dataclass(frozen=True)
class Table:
    header: list[str]
    rows: list[list[str]]


def _cells(line: str) -> list[str]:
    return [cell.strip() for cell in line.strip().strip("|").split("|")]


def report_tables(text: str) -> dict[str, list[Table]]:
    """The Markdown tables of a REPORT.md, by the heading they sit under (in order)."""
    tables: dict[str, list[Table]] = {}
    heading = ""
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        line = lines[i]
        match = HEADING.match(line)
        if match:
            heading = match.group(1)
        elif (
            line.startswith("|") and i + 1 < len(lines) and re.fullmatch(r"\|(\s*:?-+:?\s*\|)+", lines[i + 1])
        ):
            header, rows = _cells(line), []
            i += 2
            while i < len(lines) and lines[i].startswith("|"):
                rows.append(_cells(lines[i]))
                i += 1
            tables.setdefault(heading, []).append(Table(header, rows))
            continue
        i += 1
    return tables


@dataclass(frozen=True)
class Spec:
    profile: str
    heading: str
    columns: list[str] | None = None
    where: dict[str, str] | None = None
    table: int = 0


def parse_spec(text: str) -> Spec:
    """`paper "Heading" columns="a,b" where="a=x" table=1` -> Spec."""
    try:
        profile, heading, *options = shlex.split(text)
    except ValueError as err:
        raise PantryError(f"malformed from-report comment {text!r}: {err}") from None
    fields: dict = {}
    for option in options:
        key, sep, value = option.partition("=")
        if not sep or key not in ("columns", "where", "table"):
            raise PantryError(
                f"from-report comment {text!r}: unknown option {option!r} (columns=, where=, table=)"
            )
        if key == "columns":
            fields["columns"] = [c.strip() for c in value.split(",")]
        elif key == "where":
            pairs = [p.partition("=") for p in value.split(",")]
            fields["where"] = {k.strip(): v.strip() for k, _, v in pairs}
        else:
            fields["table"] = int(value)
    return Spec(profile, heading, **fields)


def render_table(tables: dict[str, list[Table]], spec: Spec, source: str) -> str:
    """The block's Markdown table, from the REPORT.md's tables."""
    found = tables.get(spec.heading, [])
    if len(found) <= spec.table:
        raise PantryError(f"{source} has no table {spec.table} under the heading {spec.heading!r}")
    table = found[spec.table]
    columns = spec.columns or table.header
    named = [*(spec.columns or []), *(spec.where or {})]
    missing = [c for c in named if c not in table.header]
    if missing:
        raise PantryError(
            f"{source}, {spec.heading!r}: no column {missing[0]!r} (it has {', '.join(table.header)})"
        )
    twice = [c for c in named if table.header.count(c) > 1]
    if twice:  # header.index would pick the first of them, silently
        raise PantryError(f"{source}, {spec.heading!r}: column {twice[0]!r} is ambiguous (the table has two)")
    # the whole table by position: a header may repeat a name (the sim's perception and its seconds)
    index = [table.header.index(c) for c in columns] if spec.columns else list(range(len(table.header)))
    where = [(table.header.index(k), v) for k, v in (spec.where or {}).items()]
    rows = [row for row in table.rows if all(row[i] == v for i, v in where)]
    if not rows:
        raise PantryError(f"{source}, {spec.heading!r}: no row has {spec.where}")
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(row[i] for i in index) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def regenerate(doc: str, reports: dict[str, str], sources: dict[str, str] | None = None) -> str:
    """`doc` with every from-report block of a profile in `reports` (profile -> REPORT.md text) refilled."""
    parsed = {profile: report_tables(text) for profile, text in reports.items()}
    sources = sources or {profile: f"the {profile} REPORT.md" for profile in reports}

    def fill(match: re.Match) -> str:
        spec = parse_spec(match.group("spec"))
        if spec.profile not in parsed:
            return match.group(0)
        body = render_table(parsed[spec.profile], spec, sources[spec.profile])
        return match.group(1) + body + match.group(4)

    return BLOCK.sub(fill, doc)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m pantry.report.results_doc", description=__doc__.split("\n")[0]
    )
    parser.add_argument("docs", nargs="+", help="Markdown files holding from-report blocks")
    parser.add_argument("--report", action="append", default=[], metavar="PROFILE=REPORT.md", required=True)
    parser.add_argument("--check", action="store_true", help="change nothing; exit 1 if a block is stale")
    args = parser.parse_args(argv)
    try:
        reports, sources = {}, {}
        for item in args.report:
            profile, sep, path = item.partition("=")
            if not sep:
                raise PantryError(f"--report takes PROFILE=PATH, got {item!r}")
            try:
                reports[profile] = Path(path).read_text(encoding="utf-8")
            except OSError as err:
                raise PantryError(f"cannot read {path!r}: {err.strerror or err}") from None
            sources[profile] = path
        stale = []
        for name in args.docs:
            try:
                doc = Path(name).read_text(encoding="utf-8")
            except OSError as err:
                raise PantryError(f"cannot read {name!r}: {err.strerror or err}") from None
            new = regenerate(doc, reports, sources)
            if new != doc:
                stale.append(name)
                if not args.check:
                    write_bytes(name, new.encode("utf-8"))
    except PantryError as err:
        print(f"results_doc: error: {err}", file=sys.stderr)
        return 2
    for name in stale:
        print(f"{name}: {'stale' if args.check else 'rewritten'}")
    return 1 if args.check and stale else 0


if __name__ == "__main__":
    sys.exit(main())
