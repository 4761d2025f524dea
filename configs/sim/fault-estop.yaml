# Fault: the e-stop button is pressed at t = 10 s and not released. Motor power is cut (SIP FLAGS
# bit 5 set, bit 0 cleared); every motion command is refused until ENABLE 1 after a release.
name: fault-estop
description: "e-stop pressed at t = 10 s, never released"
estop:
  pressed_at_s: 10.0
