"""The soak benchmark: a short real soak, the verdicts on made-up windows, bad arguments."""

from __future__ import annotations

import argparse
import json

import jax
import numpy as np
import pytest

from mppi_gym.bench.soak import (
    COMPILE_EVENT,
    CompileCounter,
    SoakThresholds,
    soak,
    summarize_windows,
    theil_sen,
    window_bounds,
)
from mppi_gym.cli import build_parser

SMALL = {"num_samples": 16, "horizon": 6}


def windows(medians, rss, warmup=1, size=100):
    """Window rows as the soak writes them; the first ``warmup`` are warm-up."""
    return [{"start_call": i * size, "end_call": (i + 1) * size, "warmup": i < warmup,
             "median_ms": float(m), "rss_mib": float(r)}
            for i, (m, r) in enumerate(zip(medians, rss, strict=True))]


def test_short_soak_writes_every_field(tmp_path):
    path = tmp_path / "soak.json"
    doc = soak("mppi_gym/PointNav-v0", engine="mujoco", calls=300, warmup_calls=100,
               window=100, seed=3, engine_options=["nthread=1"], json_path=path, **SMALL)
    on_disk = json.loads(path.read_text())
    assert on_disk["status"] == doc["status"] == "done"
    assert {"date", "command", "machine"} <= set(on_disk)
    assert on_disk["machine"]["cores"] >= 1
    assert on_disk["measurement"]["compile_event"] == COMPILE_EVENT
    assert on_disk["config"]["num_samples"] == 16 and on_disk["config"]["seed"] == 3
    assert on_disk["engine"] == "mujoco" and on_disk["engine_settings"]["nthread"] == 1
    rows = on_disk["windows"]
    assert [(w["start_call"], w["end_call"], w["warmup"]) for w in rows] == [
        (0, 100, True), (100, 200, False), (200, 300, False)]
    for w in rows:
        assert 0 < w["median_ms"] <= w["p95_ms"] <= w["max_ms"] < 5e3
        assert w["rss_mib"] > 50 and w["live_arrays"] >= 1
    # The jitted update (and the sampler) compile while warming up, never after.
    assert on_disk["compiles"]["warmup"] >= 1 and rows[0]["compiles"] >= 1
    assert on_disk["compiles"]["after_warmup"] == 0
    summary = on_disk["summary"]
    assert summary["post_warmup_windows"] == 2
    assert abs(summary["rss"]["growth_pct"]) < 5
    assert summary["verdicts"]["recompilation"]["passed"]
    assert set(summary["verdicts"]) == {"rss_growth", "act_time_trend", "recompilation"}
    assert on_disk["passed"] == all(v["passed"] for v in summary["verdicts"].values())
    assert on_disk["act_ms_after_warmup"]["count"] == 200
    # 300 steps of PointNav: at least one episode ends (success or the 250-step limit).
    assert on_disk["episodes"]["completed"] >= 1
    assert on_disk["episodes"]["successes"] <= on_disk["episodes"]["completed"]


def test_flat_windows_pass():
    rng = np.random.default_rng(0)
    medians = 10 + 0.3 * rng.standard_normal(50)  # 3 % scatter, no trend
    rss = 500 + rng.uniform(0, 2, 50)  # MiB, jitter well under 5 %
    summary = summarize_windows(windows(medians, rss), compiles_after_warmup=0)
    assert summary["passed"], summary["verdicts"]
    # The line through 49 windows of 3 % scatter moves by ~1.5 % (one standard error).
    assert abs(summary["act_ms"]["trend"]["relative_change_pct"]) < 6


def test_a_leak_a_trend_and_a_recompile_each_fail():
    flat = np.full(40, 10.0)
    rss = np.linspace(500, 540, 40)  # +8 % RSS over the run
    verdicts = summarize_windows(windows(flat, rss), compiles_after_warmup=0)["verdicts"]
    assert not verdicts["rss_growth"]["passed"]
    assert verdicts["rss_growth"]["value"] == pytest.approx(100 * (rss[-1] / rss[1] - 1))
    assert verdicts["act_time_trend"]["passed"] and verdicts["recompilation"]["passed"]
    # A transient peak that is freed again still counts: the largest growth is the verdict.
    peak = windows(flat, [500] * 20 + [530] + [500] * 19)
    summary = summarize_windows(peak, compiles_after_warmup=0)
    assert summary["rss"]["growth_pct"] == 0 and not summary["verdicts"]["rss_growth"]["passed"]

    slower = windows(np.linspace(10, 12, 40), np.full(40, 500.0))  # act time +20 %
    trend = summarize_windows(slower, compiles_after_warmup=0)
    assert trend["verdicts"]["act_time_trend"]["value"] == pytest.approx(20, rel=0.05)
    assert not trend["passed"]
    faster = windows(np.linspace(12, 10, 40), np.full(40, 500.0))
    assert not summarize_windows(faster, compiles_after_warmup=0)["verdicts"][
        "act_time_trend"]["passed"]  # a trend either way is a trend

    recompiled = summarize_windows(windows(flat, np.full(40, 500.0)), compiles_after_warmup=1)
    assert not recompiled["verdicts"]["recompilation"]["passed"] and not recompiled["passed"]
    loose = SoakThresholds(rss_growth_pct=10, act_trend_pct=25, compiles_after_warmup=1)
    assert summarize_windows(slower, compiles_after_warmup=1, thresholds=loose)["passed"]


def test_warmup_windows_are_left_out_and_noise_spikes_do_not_make_a_trend():
    medians = np.full(30, 10.0)
    medians[:5] = 50.0  # warm-up: compilation
    medians[[12, 19, 25]] = 40.0  # three windows slowed by another process
    rss = [100.0] * 5 + [400.0] * 25  # warm-up allocates
    summary = summarize_windows(windows(medians, rss, warmup=5), compiles_after_warmup=0)
    assert summary["post_warmup_windows"] == 25
    assert summary["rss"]["baseline_mib"] == 400 and summary["passed"]
    # Least squares would be pulled by the spikes; Theil-Sen is not.
    assert summary["act_ms"]["trend"]["relative_change_pct"] == pytest.approx(0, abs=1e-9)


def test_no_rss_reading_fails_rather_than_passes():
    summary = summarize_windows(windows(np.full(5, 1.0), [np.nan] * 5),
                                compiles_after_warmup=0)
    assert not summary["verdicts"]["rss_growth"]["passed"]


def test_theil_sen_recovers_a_line_and_subsamples_long_runs():
    x = np.arange(2000, dtype=float)
    slope, intercept = theil_sen(x, 3.0 + 0.5 * x)
    assert (slope, intercept) == pytest.approx((0.5, 3.0))


def test_window_bounds_split_at_the_end_of_warmup():
    assert window_bounds(1000, 250, 200) == [(0, 200), (200, 250), (250, 450), (450, 650),
                                             (650, 850), (850, 1000)]
    assert window_bounds(300, 0, 100) == [(0, 100), (100, 200), (200, 300)]


@pytest.mark.parametrize(("kwargs", "named"), [
    ({"calls": 100, "warmup_calls": 200, "window": 10}, "warmup_calls=200"),
    ({"calls": 150, "warmup_calls": 100, "window": 30}, "window=30"),
    ({"calls": 100, "warmup_calls": 0, "window": 0}, "window=0"),
    ({"calls": 100, "warmup_calls": 0, "window": -5}, "window=-5"),
    ({"calls": 100, "warmup_calls": -1, "window": 10}, "warmup_calls=-1"),
])
def test_bad_arguments_name_the_value(kwargs, named):
    with pytest.raises(ValueError, match=named):
        soak("mppi_gym/PointNav-v0", engine="mujoco", **kwargs)


def test_a_recompile_after_warmup_is_counted():
    def doubled(a):
        return a * 2

    f = jax.jit(doubled)
    # NumPy inputs: making JAX arrays (jnp.ones) would compile something of its own.
    with CompileCounter() as counter:
        f(np.ones(3)).block_until_ready()
        counter.phase = "after_warmup"
        f(np.ones(3)).block_until_ready()  # cached: no compile
        assert counter.count("after_warmup") == 0
        f(np.ones(4)).block_until_ready()  # a new shape: compiles again
    f(np.ones(5)).block_until_ready()  # closed: no longer listening
    record = counter.record()
    assert (record["warmup"], record["after_warmup"]) == (1, 1)
    assert record["after_warmup_functions"] == ["jit(doubled)"]
    assert record["traces"] == {"warmup": 1, "after_warmup": 1}


def test_the_command_parses_and_rejects_bad_values(tmp_path, capsys):
    parser = build_parser()  # soak's own options and the shared ones (mppi_gym.cli_args)
    args = parser.parse_args(["soak", "--json", str(tmp_path / "s.json"), "--engine", "mujoco",
                              "--calls", "500", "--warmup", "100", "--window", "50",
                              "--engine-option", "nthread=1", "--samples", "16"])
    assert (args.calls, args.warmup, args.window, args.samples) == (500, 100, 50, 16)
    assert args.func.__name__ == "cmd_soak" and args.engine_option == ["nthread=1"]
    with pytest.raises(SystemExit, match="window=100"):
        args.func(argparse.Namespace(**{**vars(args), "window": 100, "calls": 250}))
    with pytest.raises(SystemExit):
        parser.parse_args(["soak", "--json", "x.json", "--window", "0"])
    assert "must be >= 1" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        parser.parse_args(["soak", "--json", "x.json", "--env", "mppi_gym/Nope-v0"])
