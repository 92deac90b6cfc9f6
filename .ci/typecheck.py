"""The type check with a baseline of allowed errors that only shrinks.

``python .ci/typecheck.py`` runs mypy (settings in pyproject.toml's ``[tool.mypy]``) and
compares the errors per file with ``.ci/mypy-baseline.json``: a file with more errors than
its baseline fails the check (a new file's baseline is 0). ``--update`` writes the counts of
this run for the files that have fewer errors than allowed, so the baseline only shrinks;
it never raises an entry.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BASELINE = ROOT / ".ci" / "mypy-baseline.json"
ERROR = re.compile(r"^(?P<file>[^:\s]+\.py):\d+(?::\d+)?: error: ")


def run_mypy() -> tuple[Counter, str]:
    proc = subprocess.run(
        [sys.executable, "-m", "mypy", "--no-error-summary", "--no-pretty"],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    if proc.returncode not in (0, 1):  # 2: mypy itself failed (a crash, bad settings)
        sys.exit(f"typecheck: mypy failed (exit {proc.returncode}): {proc.stderr.strip()}")
    counts: Counter = Counter()
    for line in proc.stdout.splitlines():
        m = ERROR.match(line)
        if m:
            counts[m["file"]] += 1
    return counts, proc.stdout


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--update", action="store_true", help="shrink the baseline to this run")
    parser.add_argument(
        "--init", action="store_true", help="write the baseline from scratch (a new project)"
    )
    args = parser.parse_args(argv)
    counts, output = run_mypy()
    total = sum(counts.values())
    if args.init:
        BASELINE.write_text(json.dumps(dict(sorted(counts.items())), indent=1) + "\n")
        print(f"typecheck: baseline written: {total} errors in {len(counts)} files")
        return 0
    baseline = json.loads(BASELINE.read_text()) if BASELINE.is_file() else {}
    over = {f: (n, baseline.get(f, 0)) for f, n in counts.items() if n > baseline.get(f, 0)}
    allowed = sum(baseline.values())
    if over:
        for f in sorted(over):
            print("\n".join(line for line in output.splitlines() if line.startswith(f + ":")))
        for f, (n, b) in sorted(over.items()):
            print(f"typecheck: {f}: {n} errors, the baseline allows {b}")
        return 1
    shrunk = {f: b for f, b in baseline.items() if counts.get(f, 0) < b}
    if args.update and shrunk:
        new = {f: min(b, counts.get(f, 0)) for f, b in baseline.items()}
        BASELINE.write_text(
            json.dumps({f: n for f, n in sorted(new.items()) if n}, indent=1) + "\n"
        )
        print(f"typecheck: baseline shrunk to {total} errors (was {allowed})")
        return 0
    hint = " (python .ci/typecheck.py --update shrinks the baseline)" if shrunk else ""
    print(f"typecheck: {total} errors, the baseline allows {allowed}{hint}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
