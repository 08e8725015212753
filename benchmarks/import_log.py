"""Recover result files from benchmark reports printed in a log (a GPU run's logs are what comes
back when its result files do not): every ``## name`` report in the logs becomes
``results/name.md`` and ``results/name.json``, as ``write_report`` would have written them
(numbers as printed, to four significant digits).

    python benchmarks/import_log.py LOG... [--out benchmarks/results]
"""
from __future__ import annotations

import argparse
import re
from pathlib import Path

from mre_graph.benchmark import Table, write_report

HERE = Path(__file__).parent


def _value(cell: str):
    try:
        return float(cell) if re.fullmatch(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?", cell) else cell
    except ValueError:
        return cell


def reports(text: str) -> list[tuple[str, dict, list[Table]]]:
    """(name, machine info, tables) of each report in ``text``."""
    out = []
    for block in re.split(r"^(?=## )", text, flags=re.M)[1:]:
        lines = block.splitlines()
        name = lines[0][3:].strip()
        info: dict = {}
        tables: list[Table] = []
        for line in lines[1:]:
            if line.startswith("Machine: "):
                for part in re.split(r", (?=\w+: )", line[len("Machine: "):]):
                    key, _, value = part.partition(": ")
                    info[key] = value
            elif line.startswith("Command: `"):
                info["command"] = line[len("Command: `"):].rstrip("`")
            elif line.startswith("### "):
                tables.append(Table(line[4:], []))
            elif line.startswith("|") and tables:
                if set(line.strip()) <= {"|", "-"}:
                    continue  # the header's rule
                cells = [c.strip() for c in line.strip()[1:-1].split(" | ")]  # a cell may hold "|x|"
                if not tables[-1].columns:
                    tables[-1].columns = cells
                else:
                    tables[-1].add(*[_value(c) for c in cells])
            elif line.startswith("- ") and tables:
                tables[-1].notes.append(line[2:])
            elif line.startswith("## "):
                break
        if tables:
            out.append((name, info, tables))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("logs", nargs="+", type=Path)
    ap.add_argument("--out", default=str(HERE / "results"))
    args = ap.parse_args()
    found = {}
    for log in args.logs:
        for name, info, tables in reports(log.read_text(errors="replace")):
            info["recovered_from"] = f"the report printed in {log.name}"
            found[name] = (info, tables)  # a report printed again later (after each case) replaces the earlier
    for name, (info, tables) in found.items():
        write_report(name, tables, info, args.out, quiet=True)
        print(f"{name}: {len(tables)} tables")


if __name__ == "__main__":
    main()
