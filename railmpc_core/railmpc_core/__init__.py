"""railmpc_core: the pure-Python core of railmpc (no ROS import anywhere in this package).

Vehicle model, discretisation, track input, controllers (passive, skyhook, LMI-MPC), analytical and
simulated RMS. SI units throughout; %g, mm and kN appear only in `railmpc_core.report`.
"""

import os

# The LMI solver works on many small dense matrices: multi-threaded BLAS only adds overhead there (one
# solve measured 870 ms with OpenBLAS threads against 43 ms with one). Set before numpy is first imported;
# a user's explicit setting wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

__version__ = "0.1.0"
