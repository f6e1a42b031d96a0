"""`handar bench` output contract beyond the basic JSON (tests/test_track_cli.py): best-of-N runs, per-stage CPU
estimate, the table; no timing thresholds here (speed is measured by the benchmark itself, not by tests)."""

import json


def test_bench_repeat_reports_every_run_and_the_best(handar):
    r = handar("bench", "--frames", "3", "--warmup", "1", "--repeat", "2", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["repeats"] == 2 and len(out["pairs_per_second_runs"]) == 2
    assert abs(out["pairs_per_second"] - max(out["pairs_per_second_runs"])) < 1e-6 * out["pairs_per_second"]
    est = out["stage_cpu_ms_estimate"]
    assert set(est) == set(out["stage_ms_mean"]) and all(v >= 0 for v in est.values())
    assert sum(est.values()) <= out["cpu_ms_mean"] * 1.0001          # the stages' shares of the pair's CPU time
    assert out["pairs_per_cpu_second_best"] >= out["pairs_per_cpu_second"] * 0.9999
    assert 0.0 <= out["pose_rate"] <= 1.0


def test_bench_table_and_bad_repeat(handar):
    r = handar("bench", "--frames", "2", "--warmup", "0")
    assert r.returncode == 0, r.stderr
    assert "stereo pairs per second" in r.stdout and "cpu ms" in r.stdout and "features" in r.stdout
    r = handar("bench", "--frames", "2", "--repeat", "0")
    assert r.returncode == 2 and "--repeat" in r.stderr and "Traceback" not in r.stderr


def test_bench_profile_lists_the_most_expensive_functions(handar):
    r = handar("bench", "--frames", "2", "--warmup", "1", "--profile", "5", "--json")
    assert r.returncode == 0, r.stderr
    prof = json.loads(r.stdout)["profile"]
    assert len(prof) == 5 and all(p["calls"] >= 1 and p["cum_ms_per_pair"] >= p["own_ms_per_pair"] >= 0 for p in prof)
    assert [p["own_ms_per_pair"] for p in prof] == sorted((p["own_ms_per_pair"] for p in prof), reverse=True)
    assert "cProfile" in r.stderr


def test_bench_splits_depth_and_reused_pairs(handar):
    import json

    r = handar("bench", "--frames", "7", "--warmup", "2", "--json")
    assert r.returncode == 0, r.stderr
    ds = json.loads(r.stdout)["depth_split"]
    # tracking one hand: the disparity map is recomputed every depth_interval (3) pairs, reused in between
    assert ds["depth"]["pairs"] + ds["reused"]["pairs"] == 7
    assert 2 <= ds["depth"]["pairs"] <= 3 and ds["reused"]["pairs"] >= 4
    assert ds["depth"]["segment_ms_mean"] > 0 and ds["reused"]["segment_ms_mean"] > 0
