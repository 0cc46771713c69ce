"""scripts/bench --ab: the variants and their table (crane_control.tools.bench_ab, pure)."""

from __future__ import annotations

from crane_control.tools.bench_ab import VARIANTS, ab_table, check_variants


def test_unknown_or_no_variants_are_refused_with_the_valid_names():
    assert check_variants(["base", "batch10"]) == ""
    assert "unknown variant(s) ['fast']" in check_variants(["base", "fast"])
    assert "base" in check_variants(["fast"])
    assert check_variants([]) == "--ab needs at least one variant"


def test_the_table_gives_median_and_spread_per_variant():
    runs = {
        "base": [{"missed_pct": 1.0, "cpu_pct": {"controller": 30.0}}, {"missed_pct": 3.0}],
        "batch10": [{"missed_pct": 0.5, "cpu_pct": {"controller": 22.0}}],
    }
    t = ab_table(runs).splitlines()
    assert t[0] == "| A/B, 2 alternated run(s) each | base | batch10 |"
    assert "| missed [%] | 2.00 [1.00, 3.00] | 0.50 |" in t
    assert "| CPU controller [%] | 30.0 | 22.0 |" in t
    assert not any(line.startswith("| RTT p50") for line in t)  # no run has it


def test_every_variant_changes_only_process_arguments():
    for extra in VARIANTS.values():
        assert set(extra) <= {"controller", "sim", "logger", "compose", "bringup"}
        assert all(isinstance(a, str) for args in extra.values() for a in args)
