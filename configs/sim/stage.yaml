# MobileSim/AMRISim-like timing (docs/emulator-timing.md): the simulation runs in 100 ms updates;
# a command takes effect at the first update after it arrived, and the SIP, sent right after an
# update, reports the pose of that update. A command sent in answer to a SIP therefore acts one
# cycle later than on the nominal emulator: the robot answers about one cycle late.
name: stage
description: "100 ms update step: commands and pose sampling on update boundaries"
timing:
  model: stage
  update_ms: 100.0
