"""Who may undo a safety action: the operator, proved by local access, not by being on the DDS domain.

The ROS 2 wheels' Fast DDS has no DDS Security, so every peer that reaches the domain can call any service
and set any parameter. What a peer must therefore not be able to do over DDS alone:

- release the e-stop: `ReleaseFile` arms one release only when the operator has written the release file on
  the controller's machine (named by the node's read-only ``estop_release_file``), after the e-stop latched,
  owned by the node's user (or root) and writable by no one else; the file is consumed by the release.
  Without a file configured, the e-stop holds until the node is restarted;
- loosen a safety limit: `tightening_only` refuses a run-time change that makes a limit less safe (a larger
  force clamp or slew rate, a longer timeout); tightening is allowed (it can only make the actuator safer),
  and loosening needs a restart with the operator's parameter file.
"""

from __future__ import annotations

import os
import stat
from dataclasses import dataclass


@dataclass(frozen=True)
class ReleaseFile:
    """path: the release file ("" = no remote release); uid: the user the node runs as."""

    path: str
    uid: int = os.getuid()

    def refusal(self, latched_at: float) -> str | None:
        """Why a release is refused now (None: armed), given the wall time (time.time(), s) the e-stop latched;
        an accepted release consumes the file."""
        if not self.path:
            return "no estop_release_file is configured: the e-stop holds until the node is restarted"
        try:
            st = os.stat(self.path, follow_symlinks=False)
        except OSError:
            return f"the operator's release file {self.path} is not there (write it on this machine to release)"
        if not stat.S_ISREG(st.st_mode) or st.st_uid not in (self.uid, 0):
            return f"{self.path} is not a regular file owned by uid {self.uid} or root"
        if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
            return f"{self.path} is writable by group or others (mode {stat.S_IMODE(st.st_mode):o})"
        if st.st_mtime < latched_at:
            return f"{self.path} is older than the e-stop: write it again after the stop"
        os.unlink(self.path)
        return None


def tightening_only(name: str, old: float, new: float) -> str | None:
    """Why a run-time change of safety limit `name` from `old` to `new` is refused (None: it tightens or
    keeps the limit). Every safety limit here (a clamp, a slew rate, a timeout) is looser when larger."""
    if new > old:
        return (f"parameter '{name}' = {new!r} loosens the safety limit ({old!r}): only tightening is accepted at "
                "run time; restart the node with the operator's parameter file to loosen it")
    return None
