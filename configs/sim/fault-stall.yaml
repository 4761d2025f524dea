# Plant fault: the left wheel is blocked from t = 10 s for 3 s (an obstacle). The wheel PI
# saturates and the SIP stall bit is set after drive.stall_time_s; the robot pivots on the wheel.
name: fault-stall
description: "left wheel blocked at t = 10 s for 3 s"
faults:
  stall_at_s: 10.0
  stall_for_s: 3.0
  stall_wheel: left
