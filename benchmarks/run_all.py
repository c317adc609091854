"""Run benchmark scripts and assemble their markdown output into docs/BENCHMARKS.md.

Usage: python benchmarks/run_all.py [NAME ...]   (names such as render, ply; default: all)

Each `benchmarks/bench_*.py` prints markdown to stdout. Its output is kept in docs/benchmarks/NAME.md
with the exact command, the date and the machine above it; docs/BENCHMARKS.md is then rebuilt from every
section file present, so one benchmark can be rerun (on a quiet machine) without rerunning the others.
"""

from __future__ import annotations

import datetime
import os
import platform
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
DOCS = HERE.parent / "docs"
DOC = DOCS / "BENCHMARKS.md"
SECTIONS = DOCS / "benchmarks"


def _write(path: Path, text: str) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)


def run(script: Path) -> bool:
    """Run one benchmark and store its section; False if it failed (the section says so)."""
    name = script.stem.removeprefix("bench_")
    cmd = [sys.executable, str(script.relative_to(HERE.parent))]
    print("running", " ".join(cmd[1:]), file=sys.stderr)
    res = subprocess.run(cmd, cwd=HERE.parent, capture_output=True, text=True)
    machine = f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"
    head = f"## {name}\n\n`python {cmd[1]}` ({datetime.date.today().isoformat()}, {machine})\n"
    if res.returncode != 0:
        body = f"FAILED (exit {res.returncode}):\n\n```\n{res.stderr[-3000:]}\n```\n"
    else:
        body = res.stdout.strip() + "\n"
    SECTIONS.mkdir(parents=True, exist_ok=True)
    _write(SECTIONS / f"{name}.md", head + "\n" + body)
    return res.returncode == 0


def assemble() -> None:
    parts = [
        "# Benchmarks\n",
        "Every section below is the verbatim output of the command named under its title, with the date and "
        "machine it ran on. Rerun all with `python benchmarks/run_all.py`, or one with "
        "`python benchmarks/run_all.py NAME`.\n",
    ]
    parts += [p.read_text() for p in sorted(SECTIONS.glob("*.md"))]
    _write(DOC, "\n".join(parts))
    print(f"wrote {DOC}", file=sys.stderr)


def main(names: list[str]) -> int:
    scripts = sorted(HERE.glob("bench_*.py"))
    if names:
        unknown = set(names) - {s.stem.removeprefix("bench_") for s in scripts}
        if unknown:
            print(f"unknown benchmarks: {', '.join(sorted(unknown))}", file=sys.stderr)
            return 2
        scripts = [s for s in scripts if s.stem.removeprefix("bench_") in names]
    ok = [run(s) for s in scripts]
    assemble()
    return 0 if all(ok) else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
