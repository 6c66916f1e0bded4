"""`railmpc up` and `railmpc demo` own their processes: a signal stops the whole graph (nodes first, recorder
last) and exits 128 + N; no process outlives `up`, even after its SIGKILL; a second run on the same domain or
into the same folder is refused while the first lives (not after it died); a recorder that dies, stalls or
fills its disk fails the run with the reason while the summary still comes from the sim; every failure says why.
Real processes on real DDS, in a domain of the test's own."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from railmpc_bringup.supervise import RunLocks
from recorder.analyse import LogError, decode_messages, read_log, stamp_ns

from railmpc_bringup import up
from tests.railmpc_bringup.graph import VENV, next_domain, ros_env, wait_for

RAILMPC = str(VENV / "bin" / "railmpc")


def start(*argv: str, domain: int, lock_dir: Path) -> subprocess.Popen[str]:
    env = {**ros_env(domain), "RAILMPC_LOCK_DIR": str(lock_dir)}
    return subprocess.Popen([RAILMPC, *argv], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def children(pid: int) -> list[int]:
    """The live processes whose parent is `pid`."""
    out = []
    for entry in Path("/proc").iterdir():
        try:
            if entry.name.isdigit() and int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(entry.name))
        except (OSError, IndexError, ValueError):
            continue
    return out


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def commands_logged(record: Path) -> int:
    """The samples answered by an actuator command in the closed chunks of the log being written into `record`
    (distinct stamps: the controller answers each of the sim's resends of m[0] while the graph connects, so
    many commands for sample 0 say nothing about stepping)."""
    try:
        return len({stamp_ns(msg) for f in record.glob("*.mcap")
                    for _, msg in decode_messages(read_log(f, topics=["/railmpc/actuator"]), "/railmpc/actuator")})
    except (LogError, OSError):
        return 0


def wait_running(proc: subprocess.Popen[str], n_children: int, record: Path | None = None) -> list[int]:
    """The run's processes, once all `n_children` have started and had 5 s to connect and step or, recorded
    into `record`, once the log holds commands for 100 samples (the graph is stepping)."""
    wait_for(lambda: len(children(proc.pid)) >= n_children, 60.0, f"{n_children} processes of the run")
    if record is None:
        time.sleep(5.0)
    else:
        wait_for(lambda: commands_logged(record) >= 100, 120.0, "a stepping graph", poll=0.2)
    return children(proc.pid)


@pytest.mark.parametrize(("sig", "status"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_to_up_stops_the_graph_and_finishes_the_log(tmp_path: Path, sig: int, status: int) -> None:
    run_dir = tmp_path / "run"
    proc = start("up", "--duration", "60", "--run-dir", str(run_dir), "--record", str(run_dir), "--json",
                 domain=next_domain(), lock_dir=tmp_path)  # fmt: skip
    kids = wait_running(proc, 4, run_dir)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == status, err
    assert not [k for k in kids if alive(k)], "every process of the run has ended"
    summary = json.loads(out)
    sim_log = (run_dir / "sim.log").read_text(errors="replace")[-2000:]
    assert summary["signal"] == signal.Signals(sig).name and 0 < summary["steps"] < summary["steps_expected"], (
        summary["exit_codes"], summary["failures"], sim_log)
    log = read_log(summary["record"]["path"])
    assert log.complete and log.truncated is None and summary["record"]["error"] is None
    assert f"stopped by {signal.Signals(sig).name}" in err and "Traceback" not in err


def test_a_signal_to_demo_stops_its_run_and_exits_143(tmp_path: Path) -> None:
    proc = start("demo", "--duration", "40", "--controllers", "passive", "--out", str(tmp_path / "demo"),
                 "--domain-id", str(next_domain()), domain=next_domain(), lock_dir=tmp_path)  # fmt: skip
    kids = wait_running(proc, 4)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert not [k for k in kids if alive(k)]
    assert "stopped by SIGTERM during the passive run" in err and "Traceback" not in err


def test_no_process_outlives_a_killed_up(tmp_path: Path) -> None:
    proc = start("up", "--duration", "60", "--run-dir", str(tmp_path / "run"), domain=next_domain(), lock_dir=tmp_path)
    kids = wait_running(proc, 3)
    proc.kill()
    proc.wait()
    try:
        wait_for(lambda: not [k for k in kids if alive(k)], 15.0, "the nodes to end with their parent")
    except AssertionError as exc:  # say which process is left and where it waits
        raise AssertionError(f"{exc}: {[describe(k) for k in kids if alive(k)]}") from None


def describe(pid: int) -> str:
    """A live process's command line, state and the kernel function it sleeps in (for a failure message)."""
    try:
        cmd = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace").strip()
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        wchan = Path(f"/proc/{pid}/wchan").read_text()
    except OSError as exc:
        return f"{pid}: {exc}"
    return f"{pid} [{state}, {wchan}] {cmd}"


def test_a_live_run_holds_its_domain_and_its_folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("RAILMPC_LOCK_DIR", str(tmp_path / "locks"))
    domain = next_domain()
    first = start("up", "--duration", "60", "--run-dir", str(tmp_path / "a"), "--domain-id", str(domain),
                  domain=domain, lock_dir=tmp_path / "locks")  # fmt: skip
    wait_running(first, 3)
    try:
        same_domain = start("up", "--run-dir", str(tmp_path / "b"), "--domain-id", str(domain),
                            domain=domain, lock_dir=tmp_path / "locks")  # fmt: skip
        same_folder = start("up", "--run-dir", str(tmp_path / "a"), "--domain-id", str(next_domain()),
                            domain=domain, lock_dir=tmp_path / "locks")  # fmt: skip
        for proc, what in ((same_domain, f"ROS domain {domain}"), (same_folder, f"--run-dir {tmp_path / 'a'}")):
            _, err = proc.communicate(timeout=60)
            assert proc.returncode == 2 and f"{what} is in use by another live railmpc run (pid {first.pid}" in err
            assert len(err.strip().splitlines()) == 1
    finally:
        first.send_signal(signal.SIGINT)
        first.communicate(timeout=60)


def test_a_lock_left_by_a_killed_run_is_not_stale(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("RAILMPC_LOCK_DIR", str(tmp_path))
    holder = subprocess.Popen(
        [str(VENV / "bin" / "python"), "-c",
         "import time; from railmpc_bringup.supervise import RunLocks; RunLocks().domain(7); print(1, flush=True); "
         "time.sleep(60)"], env={**os.environ, "RAILMPC_LOCK_DIR": str(tmp_path)}, stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    assert holder.stdout is not None and holder.stdout.readline().strip() == "1"
    locks = RunLocks()
    with pytest.raises(up.ConfigError, match=f"ROS domain 7 is in use by another live railmpc run \\(pid {holder.pid}"):
        locks.domain(7)
    holder.kill()
    holder.wait()
    locks.domain(7)  # the kernel dropped the dead holder's lock; its file is left and means nothing
    locks.release()


def recording_run(
    tmp_path: Path, fault: str, duration: str = "12", record: Path | None = None
) -> tuple[int, dict[str, object], str]:
    """An up run recorded into `record` (default tmp_path/rec); `fault` (kill, stop) is done to the recorder
    once the graph steps."""
    run_dir, record = tmp_path / "run", record or tmp_path / "rec"
    proc = start("up", "--duration", duration, "--run-dir", str(run_dir), "--record", str(record),
                 "--json", "--skip", "0", domain=next_domain(), lock_dir=tmp_path)  # fmt: skip
    if fault:
        wait_running(proc, 4, record)
        recorder = next(k for k in children(proc.pid) if "record" in Path(f"/proc/{k}/cmdline").read_text())
        os.kill(recorder, {"kill": signal.SIGKILL, "stop": signal.SIGSTOP}[fault])
    out, err = proc.communicate(timeout=240)
    return proc.returncode, json.loads(out), err


@pytest.mark.parametrize(
    ("fault", "reason"),
    [
        ("kill", "recorder exited mid-run (killed by SIGKILL)"),
        # realtime: a stall is told from a slow machine by wall time (run alone, tests/conftest.py)
        pytest.param("stop", "stalled: nothing from it for", marks=pytest.mark.realtime),
    ],
)
def test_a_recorder_that_dies_or_stalls_fails_the_run_which_still_reports(
    tmp_path: Path, fault: str, reason: str
) -> None:
    status, summary, err = recording_run(tmp_path, fault)
    assert status == 1 and reason in err and "Traceback" not in err, err
    assert summary["steps"] == summary["steps_expected"] == 12000 and summary["rms"] is not None
    record, failures = summary["record"], summary["failures"]
    assert isinstance(record, dict) and isinstance(failures, list) and any(reason in f for f in failures)
    if fault == "kill":  # the unfinished file is repaired beside it
        assert record["error"] and record["repaired"] and read_log(str(record["repaired"])).complete
    else:  # a stopped recorder is continued at the end and finishes its file
        assert read_log(str(record["path"])).complete


def test_a_full_disk_fails_the_run_with_the_reason(tmp_path: Path) -> None:
    small = tmp_path / "small"
    small.mkdir()
    # the recorder starts with 16 MiB free (recorder.record_node) and writes ~1.4 MiB per simulated second
    subprocess.run(["mount", "-t", "tmpfs", "-o", "size=17m", "tmpfs", str(small)], check=True)
    try:
        status, summary, err = recording_run(tmp_path, "", duration="15", record=small)
    finally:
        subprocess.run(["umount", "-l", str(small)], check=True)
    assert status == 1 and "No space left on device" in err and "Traceback" not in err, err
    assert summary["steps"] == summary["steps_expected"] == 15000 and summary["rms"] is not None
    assert "recorded" not in err


def test_every_failure_says_why(tmp_path: Path) -> None:
    domain = next_domain()
    cases = [
        (["--param", "sim:cpu_affinity=99", "--duration", "2"], "CPU(s) [99] not available"),
        (["--timeout", "1", "--duration", "30"], "--timeout 1 s reached before the sim finished its run"),
    ]
    for i, (argv, reason) in enumerate(cases):
        proc = start("up", *argv, "--run-dir", str(tmp_path / str(i)), domain=domain, lock_dir=tmp_path)
        _, err = proc.communicate(timeout=120)
        assert proc.returncode == 1 and reason in err and "Traceback" not in err, err


def test_a_read_only_or_file_run_dir_is_refused(tmp_path: Path) -> None:
    ro, a_file = tmp_path / "ro", tmp_path / "file"
    ro.mkdir()
    a_file.write_text("")
    subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=1m", "tmpfs", str(ro)], check=True)
    try:
        for run_dir, reason in ((ro, "Read-only file system"), (a_file, "exists and is not a directory")):
            proc = start("up", "--run-dir", str(run_dir), domain=next_domain(), lock_dir=tmp_path)
            _, err = proc.communicate(timeout=60)
            assert proc.returncode == 2 and reason in err and len(err.strip().splitlines()) == 1, err
    finally:
        subprocess.run(["umount", "-l", str(ro)], check=True)
