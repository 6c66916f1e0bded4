"""Which publisher sent a message (railmpc_msgs_py.writer), on real DDS in one process; and the fact the
threat model rests on: the wheels' Fast DDS has no DDS Security."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from railmpc_msgs_py.runtime import HotLoop
from railmpc_msgs_py.writer import matched_writers

from railmpc_msgs_py import contract as c
from tests.railmpc_bringup.graph import Probe, next_domain, wait_for


def test_each_message_comes_with_the_gid_the_graph_reports_for_its_publisher() -> None:
    with Probe(next_domain(), "one") as probe:
        other = probe.rclpy.create_node("two", context=probe.context)
        got: list[tuple[list[str], bytes]] = []
        hot = HotLoop.beside(probe.node)
        hot.subscribe(c.JointState, "/writer_test", lambda msg, gid: got.append((list(msg.name), gid)), 10,
                      with_writer=True)
        pubs = {"one": probe.node.create_publisher(c.JointState, "/writer_test", 10),
                "two": other.create_publisher(c.JointState, "/writer_test", 10)}
        wait_for(lambda: all(p.get_subscription_count() == 1 for p in pubs.values()), 10.0, "discovery")
        for name, pub in pubs.items():
            pub.publish(c.JointState(name=[name]))
        deadline = time.monotonic() + 5.0
        while len(got) < 2 and time.monotonic() < deadline:
            hot.spin_once(0.1)
        by_node = {info.node_name: bytes(info.endpoint_gid)[:16]
                   for info in hot.node.get_publishers_info_by_topic("/writer_test")}
        assert sorted(matched_writers(hot.node, "/writer_test")) == sorted(by_node.values())
        assert dict((names[0], gid) for names, gid in got) == by_node and by_node["one"] != by_node["two"]
        hot.destroy()
        other.destroy_node()


def test_the_wheels_fast_dds_is_built_without_dds_security() -> None:
    lib = next((Path(sys.prefix) / "lib").glob("libfastrtps.so.*"))
    data = lib.read_bytes()
    assert b"Received PID_IDENTITY_TOKEN but security is disabled" in data
    assert b"DDS:Auth:PKI-DH" not in data, "an authentication plugin is built in: SROS2 could run here"
