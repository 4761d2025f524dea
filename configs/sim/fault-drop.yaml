# Link fault: at robot time 12 s the link goes silent (no byte either way, the TCP connection
# stays up) for 3 s of wall time. The client sees stale state after 300 ms, the robot's 2 s
# watchdog stops the motors, a reconnecting driver gets back in once the link returns.
name: fault-drop
description: "link silent for 3 s at t = 12 s"
faults:
  drop_at_s: 12.0
  drop_for_s: 3.0
