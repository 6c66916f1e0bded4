"""What only the operator may undo (railmpc_core.loop.operator): the e-stop release by a local file, and
loosening a safety limit (refused at run time)."""

from __future__ import annotations

import os
import time
from pathlib import Path

from railmpc_core.loop.operator import ReleaseFile, tightening_only


def test_a_release_needs_a_fresh_private_file_of_the_operator_and_consumes_it(tmp_path: Path) -> None:
    path = tmp_path / "release"
    latched_at = time.time()
    assert "no estop_release_file" in (ReleaseFile("").refusal(latched_at) or "")
    release = ReleaseFile(str(path))
    assert "is not there" in (release.refusal(latched_at) or "")
    path.write_text("x")
    path.chmod(0o620)
    assert "writable by group or others (mode 620)" in (release.refusal(latched_at) or "")
    path.chmod(0o600)
    os.utime(path, (latched_at - 10, latched_at - 10))
    assert "older than the e-stop" in (release.refusal(latched_at) or "")
    path.touch()
    if os.getuid() == 0:  # another user's file (only root can make one here)
        os.chown(path, 12345, -1)
        assert "not a regular file owned by uid 0 or root" in (release.refusal(latched_at) or "")
        os.chown(path, 0, -1)
    assert release.refusal(latched_at) is None and not path.exists()
    assert "is not there" in (release.refusal(latched_at) or ""), "one release per file"


def test_a_safety_limit_may_be_tightened_but_not_loosened_at_run_time() -> None:
    assert tightening_only("max_force", 50e3, 500.0) is None
    assert tightening_only("max_force", 50e3, 50e3) is None
    reason = tightening_only("max_force", 500.0, 1e6)
    assert reason is not None and "'max_force' = 1000000.0 loosens the safety limit (500.0)" in reason
