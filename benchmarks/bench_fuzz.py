"""Long fuzzing campaign: thousands of corrupted inputs through the commands.

Every input kind of tests/helpers/fuzzing.py (run folders read and processed,
trolley files through calibrate's checks, parameter files through params
show/diff/convert and process --params, experiment files through
sweep --list, simulator configs loaded and simulated, line maps through map
show/export/trend/view and process --map: tests/helpers/map_fuzzing.py),
each case a valid source with one to three random corruptions, seeded
(``--seed``). Prints per kind the cases tried and how they ended (clean
result, one named error, traceback, partial output, error not naming the
file, input altered by the command), the totals and the distinct failures;
exits 1 if any traceback, partial output or altered input was seen.

    .venv/bin/python benchmarks/bench_fuzz.py [--cases N] [--map-cases N] [--seed S] [--kinds SUBSTRING]

Registered in ``make bench`` by its name (benchmarks/run_all.py runs every
bench_*.py).
"""

from __future__ import annotations

import argparse
import collections
import random
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.helpers.fuzzing import ALL_KINDS, MAP_KINDS, run_case  # noqa: E402

OUTCOMES = ("clean", "error", "traceback", "partial", "unnamed", "altered")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=300, help="cases per input kind (default 300)")
    parser.add_argument(
        "--map-cases", type=int, default=1000, help="cases per line map kind (default 1000; most fail in ~10 ms)"
    )
    parser.add_argument("--seed", default="0", help="campaign seed (default 0)")
    parser.add_argument("--kinds", default="", help="only kinds whose name contains this")
    args = parser.parse_args(argv)
    # a corrupted input that makes a command allocate without bound
    # raises MemoryError here instead of meeting the OOM killer
    try:
        import resource

        resource.setrlimit(resource.RLIMIT_AS, (6 << 30, resource.getrlimit(resource.RLIMIT_AS)[1]))
    except (ImportError, ValueError, OSError):  # pragma: no cover - not POSIX
        pass
    kinds = [name for name in ALL_KINDS if args.kinds in name]
    counts: dict[str, collections.Counter] = {}
    failures: dict[tuple[str, str, str], tuple[int, list[str], str]] = {}
    warned = collections.Counter()
    families = collections.Counter()  # corruptions of the line maps, by family
    started = time.perf_counter()
    print(
        f"fuzzing {len(kinds)} input kinds, {args.cases} cases each "
        f"({args.map_cases} for a line map), seed {args.seed!r}",
        flush=True,
    )
    print(
        f"{'input kind':34s} {'cases':>6s} " + " ".join(f"{o:>9s}" for o in OUTCOMES) + f" {'s/case':>7s}", flush=True
    )
    for name in kinds:
        kind = ALL_KINDS[name]
        counter = counts[name] = collections.Counter()
        kind_started = time.perf_counter()
        cases = args.map_cases if name in MAP_KINDS else args.cases
        for case in range(cases):
            rng = random.Random(f"{args.seed}/{name}/{case}")
            with tempfile.TemporaryDirectory() as folder:
                verdict = run_case(kind, Path(folder), rng)
            counter[verdict.outcome] += 1
            warned[name] += bool(verdict.warnings)
            if name in MAP_KINDS:
                for done in verdict.corruptions:
                    families[done.split(":")[0]] += 1
            if verdict.outcome not in ("clean", "error"):
                lines = verdict.message.strip().splitlines() or [""]
                frames = [
                    line.strip() for line in lines if line.strip().startswith("File ") and "fuzzing.py" not in line
                ]
                key = (name, verdict.outcome, (frames[-1] if frames else "") + " | " + lines[-1][:100])
                failures.setdefault(key, (case, verdict.corruptions, verdict.message))
        seconds = (time.perf_counter() - kind_started) / max(1, cases)
        print(
            f"{name:34s} {cases:6d} " + " ".join(f"{counter[o]:9d}" for o in OUTCOMES) + f" {seconds:7.3f}", flush=True
        )
    total = collections.Counter()
    for counter in counts.values():
        total.update(counter)
    cases = sum(total.values())
    print(f"{'total':34s} {cases:6d} " + " ".join(f"{total[o]:9d}" for o in OUTCOMES))
    print(
        f"cases tried: {cases} in {time.perf_counter() - started:.0f} s; tracebacks: {total['traceback']}; "
        f"partial outputs: {total['partial']}; errors not naming the file: {total['unnamed']}; "
        f"inputs altered: {total['altered']}; cases with a warning: {sum(warned.values())}"
    )
    if families:
        print(
            "line map corruptions by family: "
            + ", ".join(f"{family} {count}" for family, count in sorted(families.items()))
        )
    for (name, outcome, where), (case, corruptions, message) in failures.items():
        print(f"\n--- {outcome} in {name}, case {case}, corruptions {corruptions}\n{message[-1200:]}")
    return 1 if total["traceback"] or total["partial"] or total["altered"] else 0


if __name__ == "__main__":
    sys.exit(main())
