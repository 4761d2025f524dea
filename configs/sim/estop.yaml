# The robot's e-stop button is pressed at t = 10 s and released at t = 20 s. Pressing it cuts
# motor power (SIP FLAGS bit 5 set, bit 0 cleared); after the release the motors stay off until
# the client sends ENABLE 1 again.
name: estop
description: "e-stop pressed at 10 s, released at 20 s"
estop:
  pressed_at_s: 10.0
  released_at_s: 20.0
