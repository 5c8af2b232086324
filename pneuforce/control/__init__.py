"""The control layer: PI tuning on the linear loops, the linear MPC and its runner against the plant."""
