# Fault: at robot time 20 s the emulator dies (every socket closed, connections refused) and
# comes back 1 s later on the same port in its power-on state (pose, odometry, settings reset).
name: fault-crash
description: "emulator crash at t = 20 s, restart after 1 s (power-on state)"
faults:
  crash_at_s: 20.0
  restart_after_s: 1.0
