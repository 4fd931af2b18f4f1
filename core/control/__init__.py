"""Control: the linear MPC on a LIM and the closed loop with the nonlinear plant.
"""
