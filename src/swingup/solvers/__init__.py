"""Trajectory optimisers: DDP/iLQR (``ddp``), MPPI (``mppi``), finite-horizon LQR (``lqr``)."""
