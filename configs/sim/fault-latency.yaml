# Link fault: every byte the robot sends arrives 30 ms +/- 5 ms late (uniform jitter, order kept),
# like a slow radio bridge. Wall time; in lockstep it only slows the run down.
name: fault-latency
description: "30 ms +/- 5 ms added link latency, server->client"
seed: 6
faults:
  link_latency_ms: 30.0
  link_jitter_ms: 5.0
