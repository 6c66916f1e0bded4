"""railmpc_core: the pure-Python core of railmpc (no ROS import anywhere in this package).

Vehicle model, discretisation, track input, controllers (passive, skyhook, LMI-MPC), analytical and
simulated RMS. SI units throughout; %g, mm and kN appear only in `railmpc_core.report`.
"""

__version__ = "0.1.0"
