"""railmpc recorder: rosbag2-compatible MCAP logs of a run, the offline analyser, and replay."""

__version__ = "0.1.0"
