"""Split the test suite into N groups of about equal run time, for `.ci/run` to run at once.

Prints N lines, each a space-separated list of test files. A file's weight is its count of slow
tests (real time, subprocesses: a few seconds each) plus a little for each fast one, from pytest's
own collection; files are dealt out heaviest first to the lightest group. Every test file lands
in exactly one group (a file whose tests are all deselected still counts, so nothing is lost).
"""

from __future__ import annotations

import subprocess
import sys
from collections import Counter
from pathlib import Path

SLOW_S = 2.5  # about what a slow test takes here (the suite's slow part over its count)
FAST_S = 0.06


def collect(marker: str) -> Counter[str]:
    out = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q", "-p", "no:cacheprovider",
                          "-m", marker], capture_output=True, text=True, check=False).stdout
    return Counter(line.split("::", 1)[0] for line in out.splitlines() if "::" in line)


def main() -> int:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 2
    slow, fast = collect("slow"), collect("not slow")
    files = sorted(str(p) for p in Path("tests").glob("test_*.py"))
    weight = {f: slow[f] * SLOW_S + fast[f] * FAST_S for f in files}
    groups: list[list[str]] = [[] for _ in range(n)]
    load = [0.0] * n
    for f in sorted(files, key=lambda f: (-weight[f], f)):
        i = load.index(min(load))
        groups[i].append(f)
        load[i] += weight[f]
    for g in groups:
        print(" ".join(sorted(g)))
    print(" ".join(f"{x:.0f}" for x in load), file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
