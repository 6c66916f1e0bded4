"""The sim in real time (1 kHz wall clock) and its actuator-side command timeout."""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest
from railmpc_msgs_py.convert import decode_suspension

from railmpc_msgs_py import contract as c
from tests.railmpc_bringup.graph import Graph, Probe, load_sim_run, next_domain, railmpc_up, sim_time_past, wait_for
from tests.railmpc_msgs_py.test_runtime import can_hold_latency

DT_NS = 1_000_000  # the sample period: m[k] is stamped k * DT_NS

pytestmark = pytest.mark.realtime  # judges wall-clock behaviour: run alone (tests/conftest.py)


def test_realtime_run(tmp_path: Path) -> None:
    out = railmpc_up(
        "--controller", "skyhook", "--mode", "realtime", "--duration", "2", "--realtime-priority", "20",
        domain=next_domain(), run_dir=tmp_path,
    )  # at SCHED_FIFO as the other real-time graph tests (Graph.start_realtime): a 2-vCPU host starves it otherwise
    sim = out["sim"]
    assert out["steps"] == 2000 and sim["mode"] == "realtime"
    assert 900 < out["steps_per_s"] < 1100, "the real-time sim runs at 1 kHz"
    # Timing targets are the benchmark's business (bench/bench_graph.py); here: the loop works and measures.
    assert 0.0 <= sim["late_share"] < 1.0 and sim["late_commands"] == round(sim["late_share"] * 2000)
    assert 0 <= sim["late_commands_sim_behind"] <= sim["late_commands"]
    expected = 0 if can_hold_latency() else -1  # held when this machine allows it (cpu_latency_us 0 by default)
    assert sim["cpu_latency_us_held"] == expected and sim["cpus"], "what the OS granted is reported"
    assert 0.0 < sim["latency_ms"]["p50"] < 2.0
    assert out["rms"]["force_kN"]["leading"] > 0.5, "the skyhook forces were applied"
    assert out["diagnostics"]["controller"]["rejected_total"] == 0


def test_sigkill_of_the_controller_zeroes_the_force_within_20_ms(tmp_path: Path) -> None:
    """Judged by the sim's own clock (its record, its publish times, the samples' stamps), not by when this
    process got the messages: a probe the host descheduled drains its queue late, and its receive times
    then say nothing of when the sim applied a force."""
    domain = next_domain()
    with Graph(domain, tmp_path) as graph, Probe(domain) as probe:
        suspension = probe.record(c.SUSPENSION_TOPIC, c.JointState, c.CONTROL_QOS, decode_suspension)
        graph.start_realtime(sim={"duration": 6.0, "output_dir": str(tmp_path), "command_timeout": 0.01},
                             track={"duration": 6.0})
        wait_for(sim_time_past(suspension, 1.5), 30.0, "1.5 s of the real-time run")
        assert np.abs(suspension[-1][1].force).max() > 0.0, "skyhook force applied before the kill"
        seen = suspension[-1][1].stamp_ns  # a sample the sim published before the kill
        os.kill(graph.procs["controller"].pid, signal.SIGKILL)
        killed = time.monotonic()  # the controller is gone by now
        wait_for(sim_time_past(suspension, seen * 1e-9 + 0.2), 5.0, "the sim running on after the kill")
        graph.wait("sim", 20.0)
    summary = json.loads((tmp_path / "sim_summary.json").read_text())
    run = load_sim_run(tmp_path)
    # the sim's step at the kill: the first m[k] it published after `killed` (both on this host's monotonic
    # clock); no command can answer it or a later one
    k_killed = int(np.searchsorted(summary["t0_monotonic_s"] + run["publish_time_s"], killed))
    # in the sim's own record (1 sample = 1 ms of its clock): the last command it received, the first zero
    last_command = int(np.flatnonzero(~np.isnan(run["latency_s"]))[-1])
    assert last_command < k_killed, f"a command for step {last_command}, published after the kill (step {k_killed})"
    zero = run["forces"][last_command:].any(axis=1)
    first_zero_step = last_command + int(np.flatnonzero(~zero)[0])
    assert first_zero_step - last_command <= 20, (
        f"zero force {first_zero_step - last_command} ms after the last command"
    )
    assert not run["forces"][first_zero_step:].any()
    # what the suspension topic carried, by the samples' stamps (best effort: a starved probe misses some): the
    # zero force, within a loose 100 ms of the sim's clock after the kill, and no force after it
    after = [s for _, s in suspension if s.stamp_ns >= k_killed * DT_NS]
    first_zero = next((s.stamp_ns for s in after if not s.force.any()), None)
    assert first_zero is not None, f"no zero force among the {len(after)} samples seen after the kill"
    late_ms = (first_zero - k_killed * DT_NS) / 1e6
    assert late_ms <= 100, f"force still applied {late_ms:.0f} ms (sim time) after SIGKILL"
    assert all(not s.force.any() for s in after if s.stamp_ns > first_zero), "force came back without a controller"
