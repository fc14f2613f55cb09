"""Property: whatever the corruption of a line map, the map commands give a clean result or one
InputError naming the map, never a traceback nor a partial output, and never change the map when they fail.

The commands: ``trackcal map show``, ``map export``, ``map trend``, ``map view``
and ``process RUN --map`` (all reading the map through
trackcal.linemap.store). The corruptions and the verdict are in
tests/helpers/map_fuzzing.py and tests/helpers/fuzzing.py: truncated,
random bytes, pages overwritten, another program's SQLite file, another
schema, rows tampered so that the hash chain breaks, rows re-hashed so that
it holds. A few derandomised examples per command here, every corruption
family on ``map show``; benchmarks/bench_fuzz.py runs thousands.
"""

from __future__ import annotations

import collections
import dataclasses
import random
import tempfile
from pathlib import Path

import pytest

from tests.helpers.fuzzing import MAP_KINDS, check_kind_with_hypothesis, run_case
from tests.helpers.map_fuzzing import MAP_CORRUPTIONS, corrupt_map, map_sources

# Examples per command: a corrupted map fails in ~10 ms; a sound one costs the command (show 0.05 s, export 0.1 s,
# trend and view 0.4 s, process --map 0.5 s).
EXAMPLES = {
    "line map (show)": 30,
    "line map (export)": 12,
    "line map (trend)": 6,
    "line map (view)": 6,
    "line map (process)": 8,
}


@pytest.mark.parametrize("name", sorted(MAP_KINDS))
def test_a_corrupted_map_gives_a_clean_result_or_one_error_naming_it(name):
    check_kind_with_hypothesis(MAP_KINDS[name], EXAMPLES[name])


@pytest.mark.parametrize("family", sorted(MAP_CORRUPTIONS))
def test_every_corruption_family_gives_a_clean_result_or_one_error_naming_the_map(family):
    kind = dataclasses.replace(
        MAP_KINDS["line map (show)"], corrupt_file=lambda path, rng: [MAP_CORRUPTIONS[family](path, rng)]
    )
    outcomes = collections.Counter()
    for seed in range(5):
        with tempfile.TemporaryDirectory() as folder:
            verdict = run_case(kind, Path(folder), random.Random(f"{family}/{seed}"))
        assert verdict.outcome in ("clean", "error"), (
            f"{verdict.outcome} after {verdict.corruptions}:\n{verdict.message}"
        )
        outcomes[verdict.outcome] += 1
    if family in ("truncate", "overwrite_page", "random_file", "empty", "tamper_rows"):
        assert outcomes["error"] >= 4, (
            outcomes
        )  # the map is damaged: refused (a tamper may write a value that was there)


def test_the_corruptions_change_the_map_and_cover_every_family(tmp_path):
    source = map_sources().two_run_map
    original = source.read_bytes()
    families, changed = set(), 0
    for seed in range(60):
        path = tmp_path / f"{seed}.map"
        path.write_bytes(original)
        done = corrupt_map(path, random.Random(seed))
        families.update(item.split(":")[0] for item in done)
        # exact: the file must be left untouched, byte for byte (nothing computed is compared)
        changed += path.read_bytes() != original
    assert families == set(MAP_CORRUPTIONS)
    assert changed >= 55


def test_a_sound_map_passes_through_every_command():
    """The baseline of the verdict: uncorrupted, every map command succeeds (and process --map adds the run)."""
    for name, kind in MAP_KINDS.items():
        plain = dataclasses.replace(kind, corrupt_file=lambda path, rng: [])
        with tempfile.TemporaryDirectory() as folder:
            verdict = run_case(plain, Path(folder), random.Random(0))
        assert verdict.outcome == "clean", (name, verdict.message)
