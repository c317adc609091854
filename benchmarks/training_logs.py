"""Keep a shipped model's training logs in the repository, and re-derive docs/TRAINING.md's tables from them.

    python benchmarks/training_logs.py keep runs/sweep/RUN --name sfvae-sh0 --stage stage1
    python benchmarks/training_logs.py table            # markdown tables from src/splatfield/vae/pretrained/logs

``keep`` copies the run's config.json, provenance.json (the completed record its model file carries), log.csv
and val.csv into ``src/splatfield/vae/pretrained/logs/<name>/<stage>/`` (PROTOCOL.md section 7); ``table``
prints the samples / wall-time table and the validation table of every kept model, computed from those files
only (``splatfield.vae.training_logs``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from splatfield.errors import SplatfieldError
from splatfield.vae.model_file import SHIPPED_NAMES
from splatfield.vae.training_logs import LOGS_DIR, keep_logs, training_tables


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    k = sub.add_parser("keep", help="copy a finished run's logs under pretrained/logs/<name>/<stage>/")
    k.add_argument("run", type=Path, help="finished run folder (with model.safetensors)")
    k.add_argument("--name", required=True, choices=SHIPPED_NAMES)
    k.add_argument("--stage", required=True, help="stage folder name, sorting in training order (stage1, ...)")
    k.add_argument("--root", type=Path, default=LOGS_DIR)
    t = sub.add_parser("table", help="print docs/TRAINING.md's tables derived from the kept logs")
    t.add_argument("--root", type=Path, default=LOGS_DIR)
    a = p.parse_args(argv)
    try:
        if a.command == "keep":
            print(f"kept {a.run} as {keep_logs(a.run, a.name, a.stage, a.root)}")
        else:
            print(training_tables(a.root), end="")
    except SplatfieldError as e:
        raise SystemExit(f"error: {e}") from None


if __name__ == "__main__":
    main()
