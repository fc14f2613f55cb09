"""Benchmark of ``trackcal --help``: each command loading its workflow lazily, against importing them all first.

Run: ``.venv/bin/python benchmarks/bench_cli_startup.py [--repeats N]`` (default 7)

Each command module of :mod:`trackcal.commands` builds its parser without
importing the workflow it calls; the workflow is imported inside the
command's ``run`` when the command runs. This prints, measured in this one
run, each a fresh interpreter (wall time of the child process, start of the
interpreter included; the median of N runs, interleaved, and the range):

1. ``trackcal --help`` as shipped (lazy loading);
2. the baseline: the same, after importing every module that the commands
   import inside their functions (what ``trackcal --help`` would cost if
   each command imported its workflow at the top of its module);
3. a bare interpreter (``python -c pass``), the floor of both;
4. the ratio baseline / lazy, and the modules loaded in each.
"""

from __future__ import annotations

import argparse
import ast
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COMMANDS = ROOT / "trackcal" / "commands"

HELP = "import sys; from trackcal.cli import main; sys.argv = ['trackcal', '--help']; main()"
COUNT = "import sys, atexit; atexit.register(lambda: print('modules', len(sys.modules), file=sys.stderr)); "


def lazily_imported_modules() -> list[str]:
    """Every module that a command module imports inside a function (read with ast)."""
    found: dict[str, None] = {}
    for path in sorted(COMMANDS.glob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for function in ast.walk(tree):
            if not isinstance(function, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            for node in ast.walk(function):
                if isinstance(node, ast.Import):
                    found.update((alias.name, None) for alias in node.names)
                elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                    found[node.module] = None
    return list(found)


def child_seconds(code: str) -> tuple[float, int]:
    """Wall time of a fresh interpreter running ``code`` [s], and how many modules it had loaded at exit."""
    started = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", COUNT + code], cwd=ROOT, check=True, capture_output=True, text=True)
    seconds = time.perf_counter() - started
    modules = int(done.stderr.strip().splitlines()[-1].split()[-1])
    return seconds, modules


def measure(codes: dict[str, str], repeats: int) -> dict[str, tuple[list[float], int]]:
    """Each variant ``repeats`` times, interleaved (a busy machine slows them alike), after one warm-up run each."""
    for code in codes.values():
        child_seconds(code)  # warms the file cache: every variant then reads its modules from memory
    results: dict[str, tuple[list[float], int]] = {label: ([], 0) for label in codes}
    for _ in range(repeats):
        for label, code in codes.items():
            seconds, modules = child_seconds(code)
            results[label] = (results[label][0] + [seconds], modules)
    return results


def describe(label: str, times: list[float], modules: int) -> str:
    return (
        f"{label}: median {statistics.median(times):.3f} s (range {min(times):.3f}-{max(times):.3f} s, "
        f"{len(times)} runs), {modules} modules loaded"
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    workflows = lazily_imported_modules()
    eager = "".join(f"import {name}; " for name in workflows) + HELP
    results = measure({"floor": "pass", "lazy": HELP, "baseline": eager}, args.repeats)
    (floor, floor_modules), (lazy, lazy_modules), (baseline, baseline_modules) = (
        results["floor"],
        results["lazy"],
        results["baseline"],
    )
    print(f"the commands import {len(workflows)} modules inside their functions: {', '.join(workflows)}")
    print(describe("bare interpreter (python -c pass)", floor, floor_modules))
    print(describe("trackcal --help, workflows loaded lazily (as shipped)", lazy, lazy_modules))
    print(describe("baseline: trackcal --help after importing every command's workflow", baseline, baseline_modules))
    ratio = statistics.median(baseline) / statistics.median(lazy)
    above_floor = (statistics.median(baseline) - statistics.median(floor)) / (
        statistics.median(lazy) - statistics.median(floor)
    )
    print(f"ratio baseline / lazy: {ratio:.1f}x in wall time ({above_floor:.1f}x above the bare interpreter)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
