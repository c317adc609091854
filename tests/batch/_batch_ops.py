"""Operations for the batch tests: importable by name, so that worker processes can unpickle them."""

from __future__ import annotations

import os


class CountSplats:
    """Writes the input's splat count (a failure for a file that is not a scene)."""

    def __call__(self, src: str, dst: str) -> None:
        import splatfield as sf

        n = len(sf.load(src))
        with open(dst, "w") as f:
            f.write(f"{n} {os.environ.get('OMP_NUM_THREADS')}\n")
