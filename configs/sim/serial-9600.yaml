# A PatrolBot on its serial port (docs/emulator-timing.md): bytes paced at the line's baud, 9600
# at power-on. ARIA (and this driver) switch the line to 38400 with HOSTBAUD after CONFIG; the
# firmware here honours it. At 9600 a 40-byte SIP takes ~42 ms on the wire, at 38400 ~10 ms;
# a VEL + RVEL pair adds ~19 ms / ~5 ms before the firmware has it. Plus the firmware's command
# pick-up and the age of the state a SIP reports (assumed values, not published for uARCS).
# sim://serial-9600 reaches the emulator through a pseudo-terminal (a real serial port to the
# driver); `patrolbot sim --pty --scenario serial-9600` serves one.
name: serial-9600
description: "serial line paced at 9600 baud (HOSTBAUD 38400 honoured), 10 ms pick-up, 10 ms SIP age"
wire:
  pace: true
  baud: 9600
  hostbaud: true
timing:
  command_pickup_ms: 10.0
  sip_sample_age_ms: 10.0
