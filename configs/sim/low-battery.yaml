# A tired battery: starts at 11.8 V and sags 3 V/h, so it crosses the 11.5 V low-battery
# alarm after about 6 minutes. SIP BATTERY/BATTERYX10 and STATEOFCHARGE follow it.
name: low-battery
description: "battery starts at 11.8 V, sags 3 V/h"
battery:
  start_v: 11.8
  sag_v_per_h: 3.0
