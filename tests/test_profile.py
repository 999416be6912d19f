"""`mppi-gym profile` on Warp's CPU device: each variant's rollout and the agent's act, stage by
stage, through the engine's and the agent's public stage timers."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("mujoco_warp")

from mppi_gym.cli import main
from mppi_gym.engines.warp import WarpEngine


def test_profile_writes_every_variant_and_the_acts_stages(tmp_path, capsys):
    path = tmp_path / "profile.json"
    assert main(["profile", "--env", "mppi_gym/PointNav-v0", "--k", "4", "--repeats", "2",
                 "--warm-steps", "1", "--engine-option", "device=cpu",
                 "--variant", "allsensors:skip_unrecorded_sensors=0", "--agent",
                 "--json", str(path)]) == 0
    doc = json.loads(path.read_text())
    assert doc["command"].startswith("mppi-gym profile") and doc["machine"]["cores"] >= 1
    assert set(doc["variants"]) == {"base", "allsensors"}
    base, levels = doc["variants"]["base"], doc["variants"]["allsensors"]
    assert (base["settings"]["skip_unrecorded_sensors"]
            and not levels["settings"]["skip_unrecorded_sensors"])
    assert base["settings"]["device"] == "cpu" and not base["cuda_graph"]
    for row in (base, levels):
        assert set(row["rollout_stages_ms"]) == set(WarpEngine.STAGES)
        assert row["rollout_ms"] > 0 and row["graph_replay_ms"] > 0
    for name in ("base", "allsensors"):
        act = doc["agent_ms"][name]
        assert {"act", "rollout", "update", "host", "launch"} <= set(act)
        assert act["act"] >= act["rollout"]
    assert "wrote" in capsys.readouterr().err


def test_profile_rejects_unknown_settings_at_once(capsys):
    with pytest.raises(SystemExit):
        main(["profile", "--variant", "x:iteratons=4", "--json", "unused.json"])
    assert "WarpSettings has no field 'iteratons'" in capsys.readouterr().err
