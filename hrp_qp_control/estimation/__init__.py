"""The floating base from what a robot senses (IMU, joints, contacts) instead of the simulator's
truth: the kinematic-inertial estimator and its errors against the truth (docs/estimation.md)."""
