"""Recorder benchmark: cost per message of the MCAP writer, and a loss-free 1 kHz recording of every topic.

    python bench/bench_recorder.py [--duration 20] [--rate 1000] [--domain 151] [--up N] [--json]

1. writer: `McapWriter.write` of pre-serialised CDR (a 15-value JointState, as /railmpc/vehicle carries)
   in a loop, no ROS: microseconds per message, including chunk flushes.
2. graph: a recorder process (the real `record` node, raw subscriptions) and a publisher process that
   publishes every railmpc topic of the contract (track, vehicle, suspension, actuator, step, clock at
   R Hz, diagnostics at 10 Hz) with the contract's QoS for D s. Reported: messages published and
   recorded per topic (loss = difference), the recorder's CPU time per message (utime + stime from
   /proc over the run, divided by messages recorded) and its share of one core.

3. `--stress N`: the graph benchmark (8 s) with four extra CPU-bound processes and the recorder at nice 5,
   N times without and with the recorder's Fast DDS profile (recorder/fastdds_localhost.xml): lost messages.
4. `--up N`: N five-second `railmpc up --controller skyhook` runs per mode (lock-step, realtime) without
   and with the recorder: steps/s, and per recorded topic the first recorded sample k and the samples
   missing after it (the start race and losses of docs/recorder.md).

All processes keep DDS on loopback in their own ROS_DOMAIN_ID.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CLK_TCK = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK  # utime + stime


def bench_writer(n: int = 200_000) -> dict[str, float]:
    from recorder.mcap_writer import McapWriter
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    t = store.types
    msg = t["sensor_msgs/msg/JointState"](
        header=t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=1, nanosec=0), frame_id=""),
        name=[f"channel_{i}" for i in range(15)],
        position=__import__("numpy").arange(15.0),
        velocity=__import__("numpy").zeros(0),
        effort=__import__("numpy").zeros(0),
    )
    data = bytes(store.serialize_cdr(msg, "sensor_msgs/msg/JointState"))
    with tempfile.TemporaryDirectory() as tmp:
        w = McapWriter(Path(tmp) / "bench.mcap")
        ch = w.add_topic("/railmpc/vehicle", "sensor_msgs/msg/JointState")
        start = time.perf_counter()
        for k in range(n):
            w.write(ch, data, k, k, k)
        w.close()
        elapsed = time.perf_counter() - start
        size = (Path(tmp) / "bench.mcap").stat().st_size
    return {"messages": n, "us_per_message": 1e6 * elapsed / n, "bytes_per_message": size / n, "cdr_bytes": len(data)}


def publisher(duration: float, rate: float) -> int:
    """Publish every contract topic at `rate` Hz (diagnostics at 10 Hz) for `duration` s; print the counts."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Header

    from railmpc_msgs_py import contract as c

    rclpy.init()
    node = rclpy.create_node("bench_publisher")
    topics = [
        (c.TRACK_TOPIC, JointState, c.TRACK_QOS),
        (c.VEHICLE_TOPIC, JointState, c.CONTROL_QOS),
        (c.SUSPENSION_TOPIC, JointState, c.CONTROL_QOS),
        (c.ACTUATOR_TOPIC, JointState, c.CONTROL_QOS),
        (c.STEP_TOPIC, Header, c.STEP_QOS),
        (c.CLOCK_TOPIC, Clock, c.CLOCK_QOS),
        (c.DIAGNOSTICS_TOPIC, DiagnosticArray, c.DIAGNOSTICS_QOS),
    ]
    pubs = {name: node.create_publisher(msg_type, name, qos) for name, msg_type, qos in topics}
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and any(p.get_subscription_count() == 0 for p in pubs.values()):
        time.sleep(0.05)
    time.sleep(0.5)
    counts = dict.fromkeys(pubs, 0)
    n = int(duration * rate)
    period = 1.0 / rate
    start = time.monotonic()
    for k in range(n):
        stamp = Header().stamp
        stamp.sec, stamp.nanosec = divmod(k * 1_000_000, 1_000_000_000)
        vehicle = JointState(name=list(c.VEHICLE_CHANNELS), position=[0.001 * k] * 15)
        vehicle.header.stamp = stamp
        track = JointState(name=list(c.TRACK_JOINTS), velocity=[0.01, -0.01])
        track.header.stamp = stamp
        susp = JointState(name=list(c.SUSPENSION_JOINTS), position=[0.0, 0.0], velocity=[0.0, 0.0], effort=[1.0, 2.0])
        susp.header.stamp = stamp
        act = JointState(name=list(c.SUSPENSION_JOINTS), effort=[1.0, 2.0])
        act.header.stamp = stamp
        for name, msg in (
            (c.TRACK_TOPIC, track),
            (c.VEHICLE_TOPIC, vehicle),
            (c.SUSPENSION_TOPIC, susp),
            (c.ACTUATOR_TOPIC, act),
            (c.STEP_TOPIC, Header(stamp=stamp, frame_id="realtime")),
            (c.CLOCK_TOPIC, Clock(clock=stamp)),
        ):
            pubs[name].publish(msg)
            counts[name] += 1
        if k % max(1, int(rate / 10)) == 0:
            d = DiagnosticArray(header=Header(stamp=stamp), status=[DiagnosticStatus(name="railmpc/bench")])
            pubs[c.DIAGNOSTICS_TOPIC].publish(d)
            counts[c.DIAGNOSTICS_TOPIC] += 1
        delay = start + (k + 1) * period - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    late = time.monotonic() - start - duration
    time.sleep(0.5)
    print(json.dumps({"published": counts, "late_s": late}))
    node.destroy_node()
    rclpy.shutdown()
    return 0


def _nice_script(tmp: str, nice: int) -> Path:
    """A tiny executable that runs the recorder under `nice` (start_recorder takes one executable path)."""
    script = Path(tmp) / "nice-record"
    script.write_text(f'#!/bin/sh\nexec nice -n {nice} {sys.executable} -m recorder.record_node "$@"\n')
    script.chmod(0o755)
    return script


def bench_graph(
    duration: float, rate: float, domain: int, nice: int = 0, busy: int = 0, dds_profile: bool = True
) -> dict[str, object]:
    """The graph benchmark; `busy` extra CPU-bound processes and the recorder at niceness `nice` stress it."""
    from recorder.control import start_recorder

    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(domain))
    env["AMENT_PREFIX_PATH"] = os.pathsep.join([sys.prefix, *filter(None, env.get("AMENT_PREFIX_PATH", "").split(":"))])
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(busy)]
    extra = [] if dds_profile else ["--no-dds-profile"]
    with tempfile.TemporaryDirectory() as tmp:
        try:
            executable = _nice_script(tmp, nice) if nice else None
            rec = start_recorder(tmp, env=env, extra_args=extra, executable=executable)
        except BaseException:
            for h in hogs:
                h.kill()
            raise
        cpu0 = cpu_seconds(rec.process.pid)
        wall0 = time.monotonic()
        pub = subprocess.run(
            [sys.executable, __file__, "--publisher", "--duration", str(duration), "--rate", str(rate)],
            env=env,
            capture_output=True,
            text=True,
            timeout=duration + 60,
        )
        cpu1 = cpu_seconds(rec.process.pid)
        wall1 = time.monotonic()
        result = rec.stop()
        for h in hogs:
            h.kill()
        if pub.returncode != 0:
            raise SystemExit(f"publisher failed: {pub.stderr}")
        published = json.loads(pub.stdout.strip().splitlines()[-1])
        size = result.path.stat().st_size
    recorded = {t: result.counts.get(t, 0) for t in published["published"]}
    messages = sum(recorded.values())
    return {
        "duration_s": duration,
        "rate_hz": rate,
        "published": published["published"],
        "recorded": recorded,
        "lost": {t: published["published"][t] - recorded[t] for t in recorded},
        "publisher_late_s": published["late_s"],
        "recorder_cpu_us_per_message": 1e6 * (cpu1 - cpu0) / max(messages, 1),
        "recorder_core_share": (cpu1 - cpu0) / (wall1 - wall0),
        "file_bytes": size,
    }


def up_trial(mode: str, domain: int, duration: float, record: bool) -> dict[str, object]:
    """One `railmpc up --controller skyhook` run, recorded or not: steps/s and, when recorded, per topic the
    first recorded sample and the samples missing after it."""
    from recorder.analyse import decode_messages, read_log, stamp_ns
    from recorder.control import start_recorder

    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(domain))
    env["AMENT_PREFIX_PATH"] = os.pathsep.join([sys.prefix, *filter(None, env.get("AMENT_PREFIX_PATH", "").split(":"))])
    cmd = [sys.executable, "-m", "railmpc_core.cli.main", "up", "--controller", "skyhook", "--mode", mode]
    cmd += ["--duration", str(duration), "--domain-id", str(domain), "--json"]
    with tempfile.TemporaryDirectory() as tmp:
        rec = start_recorder(tmp, env=env) if record else None
        up = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120 + 20 * duration)
        result = rec.stop() if rec is not None else None
        if up.returncode != 0:
            raise SystemExit(f"railmpc up failed: {up.stderr[-500:]}")
        summary = json.loads(up.stdout)
        out: dict[str, object] = {"mode": mode, "recorded": record, "steps_per_s": summary["steps_per_s"]}
        out["load"] = os.getloadavg()[0]
        if result is not None:
            contents = read_log(result.path)
            for topic in ("/railmpc/vehicle", "/railmpc/actuator", "/railmpc/track"):
                ks = sorted({stamp_ns(m) // 10**6 for _, m in decode_messages(contents, topic)})
                missing = sum(b - a - 1 for a, b in zip(ks, ks[1:], strict=False))
                out[topic] = {"first_k": ks[0] if ks else None, "missing_after_first": missing}
            out["published_by_nodes"] = {
                "actuator": summary["diagnostics"].get("controller", {}).get("commands"),
                "track": summary["diagnostics"].get("track", {}).get("published"),
            }
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=20.0)
    parser.add_argument("--rate", type=float, default=1000.0)
    parser.add_argument("--domain", type=int, default=151)
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--publisher", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--skip-graph", action="store_true", help="only the writer benchmark")
    parser.add_argument(
        "--stress",
        type=int,
        default=0,
        metavar="N",
        help="also N stressed runs (4 busy processes, recorder at nice 5) without and with the recorder's DDS profile",
    )
    parser.add_argument(
        "--up", type=int, default=0, metavar="N", help="also N railmpc up runs per mode, with and without recorder"
    )
    args = parser.parse_args()
    if args.publisher:
        return publisher(args.duration, args.rate)
    out: dict[str, object] = {"writer": bench_writer()}
    if not args.skip_graph:
        out["graph"] = bench_graph(args.duration, args.rate, args.domain)
    if args.stress:
        out["stress"] = [
            {
                "dds_profile": profile,
                **bench_graph(8.0, args.rate, args.domain + 2, nice=5, busy=4, dds_profile=profile),
            }
            for _ in range(args.stress)
            for profile in (False, True)
        ]
    if args.up:
        out["up"] = [
            up_trial(mode, args.domain + 1, 5.0, record)
            for mode in ("lockstep", "realtime")
            for record in (False, True)
            for _ in range(args.up)
        ]
    if args.json:
        print(json.dumps(out))
    else:
        w = out["writer"]
        assert isinstance(w, dict)
        print(
            f"writer: {w['us_per_message']:.2f} us/message "
            f"({w['cdr_bytes']} B CDR, {w['bytes_per_message']:.0f} B in file)"
        )
        if "graph" in out:
            g = out["graph"]
            assert isinstance(g, dict)
            print(f"graph: {args.rate:g} Hz x {len(g['published'])} topics for {args.duration:g} s")
            for topic, n in g["published"].items():
                print(f"  {topic:32s} published {n:7d} recorded {g['recorded'][topic]:7d} lost {g['lost'][topic]}")
            print(
                f"  recorder CPU {g['recorder_cpu_us_per_message']:.1f} us/message, "
                f"{100 * g['recorder_core_share']:.0f} % of a core; publisher late by {g['publisher_late_s']:.2f} s"
            )
        for run in out.get("stress", []):  # type: ignore[union-attr]
            lost = sum(run["lost"].values())
            total = sum(run["published"].values())
            print(
                f"stress (4 busy processes, recorder nice 5), DDS profile {run['dds_profile']}: lost {lost} of {total}"
            )
        for trial in out.get("up", []):  # type: ignore[union-attr]
            print(f"up: {json.dumps(trial)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
