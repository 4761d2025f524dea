# Fault: a nearly flat battery, 11.2 V at power-on (below the 11.5 V low-battery alarm), sagging
# 3 V/h. SIP BATTERY/BATTERYX10 and STATEOFCHARGE report it; the robot still drives.
name: fault-battery
description: "battery at 11.2 V (below the low-battery alarm), sagging 3 V/h"
battery:
  start_v: 11.2
  sag_v_per_h: 3.0
