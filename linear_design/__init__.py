"""Controller synthesis and analysis on the thesis' linearised 8-state half car.

Never imports mujoco: the designs here are made on the linear model only, then handed
to the simulators through the small ``Controller`` protocol.
"""
