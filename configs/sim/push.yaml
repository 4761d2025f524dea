# A lateral push: 0.2 m/s sideways (to the robot's left) for 0.5 s at t = 12 s, about 0.1 m.
# The wheels do not turn, so the push is invisible to odometry (condition C7).
name: push
description: "0.2 m/s lateral slip for 0.5 s at t = 12 s"
pushes:
  - {at_s: 12.0, duration_s: 0.5, lateral_m_s: 0.2}
