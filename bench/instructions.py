"""Instruction counts of one expression (valgrind's callgrind): old and new trees compared without the noise.

Run: ``python bench/instructions.py TREE "SETUP" "EXPRESSION" [N]``, e.g.::

    python bench/instructions.py . "import json; from solver import compute_region; \\
        d = json.load(open('examples/paper_stance.json'))" "compute_region(d, method='analytic').to_dict()"

The setup runs, then the expression 3 times (warm-up), then N times (default 10) inside one
``eval``, in ``TREE`` (its ``solver`` and ``app`` first on the path), under ``valgrind
--tool=callgrind`` collecting only inside that ``eval``; the same with N = 0 is subtracted, so the
figure is the instructions of one call, without the start-up's noise. On this shared machine wall
times drift by 2x while these counts repeat to about 1-3%: use them where two trees differ by
less than the timing noise. Needs valgrind (Debian's ``valgrind`` package).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tempfile


def collected(tree: str, setup: str, expr: str, count: int) -> int:
    """Instructions of the whole run with ``count`` timed calls."""
    # Only what runs inside the final eval() is counted (callgrind's --toggle-collect), so the
    # interpreter's start-up and the setup add nothing and no noise.
    code = (f"import sys\nsys.path.insert(0, {tree!r})\n{setup}\n"
            f"for _ in range(3): {expr}\n_timed = compile({f'for _ in range({count}): {expr}'!r}, '<timed>', 'exec')\n"
            f"eval(_timed)\n")
    with tempfile.NamedTemporaryFile("w", suffix=".py", delete=False) as f:
        f.write(code)
    try:
        out = subprocess.run(["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null", "--collect-atstart=no",
                              "--toggle-collect=*builtin_eval*", sys.executable, f.name],
                             cwd=tree, capture_output=True, text=True, check=False,
                             env={**os.environ, "PYTHONHASHSEED": "0"})
    finally:
        os.unlink(f.name)
    m = re.search(r"Collected : (\d+)", out.stderr)
    if m is None:
        sys.exit(out.stderr[-2000:])
    return int(m.group(1))


def main() -> None:
    if len(sys.argv) < 4:
        sys.exit(__doc__)
    tree, setup, expr = os.path.abspath(sys.argv[1]), sys.argv[2], sys.argv[3]
    n = int(sys.argv[4]) if len(sys.argv) > 4 else 10
    base, total = collected(tree, setup, expr, 0), collected(tree, setup, expr, n)
    print(f"{tree}: {(total - base) / n / 1e6:.3f} M instructions per call of {expr}")


if __name__ == "__main__":
    main()
