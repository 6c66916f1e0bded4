"""The real-time graph split across two network namespaces, the link between them cut for 2 s.

The test makes the namespaces itself: `ip netns` pair, a veth pair between them (10.231.0.1/24 and
10.231.0.2/24), the sim and the track node on one side, the controller on the other, discovery over that
subnet only (ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET, Fast DDS's multicast discovery on the veth) and UDP as
the one transport (FASTDDS_BUILTIN_TRANSPORTS=UDPv4: Fast DDS's shared-memory transport would carry the
data between processes of one host past any cut link). With the link down the sim gets no command: the
actuator side applies zero force within `command_timeout` (10 ms); once the link is back the loop resumes
with fresh commands, and the summary counts the outage (`command_outages`, `command_outage_max_s`).
Skipped, saying why, where `ip netns add` is not permitted (not root, no CAP_SYS_ADMIN).
"""

from __future__ import annotations

import json
import os
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from tests.railmpc_bringup.graph import Graph, load_sim_run, next_domain, wait_for

pytestmark = pytest.mark.realtime  # judges wall-clock behaviour: run alone (tests/conftest.py)

CUT_S = 2.0  # how long the link is down
DURATION = 8.0  # s of real time: about 2 s before the cut, the cut, 4 s after
COMMAND_TIMEOUT = 0.01  # s: the sim's default command_timeout
RESUME_S = 2.0  # s after the restore by which the loop must run again
SUBNET_ENV = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4"}
STARTED = "the graph is connected: the run starts"  # sim_node.realtime.STARTED


def ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, text=True)


@pytest.fixture
def split() -> Iterator[tuple[str, str, str]]:
    """Two fresh network namespaces joined by a veth pair: (sim side, controller side, the sim side's link)."""
    tag = f"{os.getpid() % 100000}"
    sides, link = (f"railmpc-pa{tag}", f"railmpc-pb{tag}"), f"rpa{tag}"
    try:
        ip("netns", "add", sides[0])
    except (OSError, subprocess.CalledProcessError) as exc:
        reason = getattr(exc, "stderr", None) or str(exc)
        pytest.skip(f"ip netns add is not permitted here ({reason.strip()}): needs root or CAP_SYS_ADMIN")
    try:
        ip("netns", "add", sides[1])
        ip("link", "add", link, "type", "veth", "peer", "name", f"rpb{tag}")
        for ns, dev, addr in ((sides[0], link, "10.231.0.1/24"), (sides[1], f"rpb{tag}", "10.231.0.2/24")):
            ip("link", "set", dev, "netns", ns)
            ip("-n", ns, "addr", "add", addr, "dev", dev)
            ip("-n", ns, "link", "set", "lo", "up")
            ip("-n", ns, "link", "set", dev, "up")
        yield sides[0], sides[1], link
    finally:
        for ns in sides:  # the veth pair goes with its namespaces
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)


def test_a_cut_link_gives_zero_force_within_the_timeout_and_the_loop_resumes(
    split: tuple[str, str, str], tmp_path: Path
) -> None:
    sim_side, controller_side, link = split
    domain, out = next_domain(), tmp_path / "out"
    with (
        Graph(domain, tmp_path, ["ip", "netns", "exec", sim_side], SUBNET_ENV) as plant,
        Graph(domain, tmp_path, ["ip", "netns", "exec", controller_side], SUBNET_ENV) as control,
    ):
        control.start("controller", controller="skyhook", mode="realtime")
        plant.start("track")
        plant.start("sim", mode="realtime", duration=DURATION, output_dir=str(out), start_timeout=20.0)
        wait_for(lambda: STARTED in plant.log("sim"), 25.0, "the sim to find the controller across the veth")
        time.sleep(2.0)
        ip("-n", sim_side, "link", "set", link, "down")
        cut = time.monotonic()  # the link is down by now (and up again by `restored`)
        time.sleep(CUT_S)
        uncut = time.monotonic()
        ip("-n", sim_side, "link", "set", link, "up")
        restored = time.monotonic()
        assert plant.wait("sim", 60.0) == 0, plant.log("sim")[-2000:]  # DURATION of real time; slack for a loaded host
    summary = json.loads((out / "sim_summary.json").read_text())
    run = load_sim_run(out)
    dt = float(run["dt"])
    published = summary["t0_monotonic_s"] + run["publish_time_s"]  # when each m[k] went out (monotonic s)
    k_cut, k_uncut, k_restored = (int(np.searchsorted(published, t)) for t in (cut, uncut, restored))
    forces, answered = np.abs(run["forces"]).sum(axis=1) > 0, ~np.isnan(run["latency_s"])
    # answered: a command for m[k] came at all. The share lost is the host's (0.56-0.90 seen on a 2-vCPU host
    # with the hypervisor stealing time), a loop that does not run answers none
    assert forces[:k_cut].mean() > 0.9 and answered[:k_cut].mean() > 0.3, "the loop ran before the cut"
    # received: when the sim took the first command for each m[k] (its clock; NaN: none came). The link was
    # down: no command for an m[k] published after the cut came before the link was up again
    received = published + run["latency_s"]
    assert not (received[k_cut:] < uncut).any(), "a command crossed the cut link"
    # zero force from command_timeout after the measurement answered by the newest command the sim took before
    # the link was up, by the sim's clock (a command's age counts from its measurement, however late a sim the
    # host descheduled across the cut takes it); u[k] is applied at a tick after m[k] went out
    j_last = int(np.flatnonzero(received < uncut).max())
    answered_at = float(published[j_last])
    zero_from = int(np.searchsorted(published, answered_at + COMMAND_TIMEOUT, side="right"))
    # u[k] is chosen at the tick that publishes m[k+1]: the last one chosen with the link down is u[k_uncut - 2]
    applied = zero_from + np.flatnonzero(forces[zero_from : k_uncut - 1])
    assert not applied.size, (
        f"force applied with the link down: u[{applied[0]}], {1e3 * (published[applied[0]] - answered_at):.1f} ms "
        f"(sim clock) after m[{j_last}], which the last command the sim took answers; the cut at step {k_cut}"
    )
    # the loop resumes: from the first of 50 samples in a row with force after the restore (at once, or about
    # 1 s later: 1.02 s in one of four runs here, Fast DDS resuming over UDP), within RESUME_S, and keeps running
    sustained = np.convolve(forces[k_restored:].astype(float), np.ones(50), "valid") == 50
    assert sustained.any(), "the loop never resumed after the restore"
    k_resume = k_restored + int(np.argmax(sustained))
    assert (k_resume - k_restored) * dt < RESUME_S, f"the loop resumed {(k_resume - k_restored) * dt:.2f} s after"
    after = slice(k_resume, None)
    assert answered[after].mean() > 0.3 and forces[after].mean() > 0.9, "the loop keeps running after it resumed"
    # the outage counted: one stretch of zero force as long as the cut (less command_timeout, plus the
    # time to the first command after the restore), in the sim's ticks: those it ran while the link was down
    # (a sim the hypervisor starves runs fewer than CUT_S / dt of them)
    cut_ticks, restore_ticks = k_uncut - k_cut, k_restored - k_cut
    assert cut_ticks > 0.5 * CUT_S / dt, f"the sim ran {cut_ticks} ticks through the {CUT_S} s cut"
    assert summary["command_outages"] >= 1
    outage = summary["command_outage_max_s"]
    assert (cut_ticks - 100) * dt < outage < restore_ticks * dt + RESUME_S, (outage, cut_ticks, restore_ticks)
    timeouts = summary["command_timeouts"]
    assert cut_ticks - 100 < timeouts < restore_ticks + RESUME_S / dt, (timeouts, cut_ticks, restore_ticks)
