# A typical secondary-suspension actuator pair (`--actuator typical`), SI units. The values are this
# project's choice of a mid-range electro-mechanical actuator, within the orders of magnitude the surveys
# describe: B. Fu, R. L. Giossi, R. Persson, S. Stichel, S. Bruni, R. Goodall, "Active suspension in
# railway vehicles: a literature survey", Railway Engineering Science 28(1), 2020,
# doi:10.1007/s40534-020-00207-w (electro-mechanical and electro-hydraulic actuators, their bandwidth and
# force limits), and R. M. Goodall, T. X. Mei, "Active suspensions", ch. 11 of S. Iwnicki (ed.), Handbook
# of Railway Vehicle Dynamics, CRC Press, 2006 (actuator bandwidth as the limit of active secondary
# suspensions). Replace them with the data sheet of the actuator on the rig.
kind: {value: lag, unit: "-", source: "first-order force lag: the dominant pole of a force-controlled actuator"}
bandwidth_hz: {value: 20.0, unit: Hz, source: "project choice: a few tens of Hz (Fu et al. 2020; Goodall & Mei 2006)"}
order: {value: 1, unit: "-", source: "first order"}
damping_ratio: {value: 0.7, unit: "-", source: "used by order 2 only"}
rate_limit: {value: 1.0e+6, unit: N/s, source: "project choice: 10 kN in 10 ms"}
rating: {value: 60.0e+3, unit: N, source: "project choice: the controller's force bound (mpc_u_max 60 kN in docs/ros.md)"}
delay_samples: {value: 1, unit: samples of dt, source: "one sample of transport delay (the bus and the drive's own loop)"}
noise_rms: {value: 10.0, unit: N, source: "project choice: load cell, ~0.02 % of a 50 kN range"}
seed: {value: 1, unit: "-", source: "numpy PCG64 seed of the load-cell noise"}
resolution: {value: 0.1, unit: N, source: "the CAN frame's force resolution (0.1 N per count)"}
