"""Run every benchmark script and write their markdown output to docs/BENCHMARKS.md.

Usage: python benchmarks/run_all.py [NAME ...]   (names such as render, ply; default: all)

Each `benchmarks/bench_*.py` prints markdown to stdout. The document records, above every section, the
exact command that produced it, the date and the machine, so anyone can rerun it.
"""

from __future__ import annotations

import datetime
import os
import platform
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
DOC = HERE.parent / "docs" / "BENCHMARKS.md"


def main(names: list[str]) -> int:
    scripts = sorted(HERE.glob("bench_*.py"))
    if names:
        scripts = [s for s in scripts if s.stem.removeprefix("bench_") in names]
    machine = f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"
    parts = [
        "# Benchmarks\n",
        "Every section below is the verbatim output of the command above it, run on "
        f"{machine} ({datetime.date.today().isoformat()}). Rerun all with `python benchmarks/run_all.py`.\n",
    ]
    failed = False
    for script in scripts:
        cmd = [sys.executable, str(script.relative_to(HERE.parent))]
        print("running", " ".join(cmd[1:]), file=sys.stderr)
        res = subprocess.run(cmd, cwd=HERE.parent, capture_output=True, text=True)
        parts.append(f"## {script.stem.removeprefix('bench_')}\n\n`python {cmd[1]}`\n")
        if res.returncode != 0:
            failed = True
            parts.append(f"FAILED (exit {res.returncode}):\n\n```\n{res.stderr[-3000:]}\n```\n")
        else:
            parts.append(res.stdout.strip() + "\n")
    tmp = DOC.with_suffix(".md.tmp")
    tmp.write_text("\n".join(parts))
    tmp.replace(DOC)
    print(f"wrote {DOC}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
