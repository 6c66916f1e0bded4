"""The per-step state machines of the ROS nodes, ROS-free: decoded values in, the next outputs out.

- `samples`: the sample grid t_k = k dt (ns), stamp order, input faults and their counts;
- `handshake`: the run the sim announces (mode, steps, vehicle) and the modes;
- `plant_run`, `lockstep`, `realtime`: the sim node's plant side in each mode;
- `track_feed`: the track node's samples ahead of the sim;
- `safety`, `control`: the controller node's sample handling behind the safety layer.

The nodes (sim_node, track_node, controller_node) only decode messages, call these, and publish what
they return; every rule about timeouts, late or stale inputs and gain paths is here, tested without DDS.
"""
