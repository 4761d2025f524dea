# Command latency: a command received at t takes effect at t + 30 ms +/- 5 ms (uniform jitter),
# in order (condition C5).
name: latency
description: "30 ms +/- 5 ms command latency"
seed: 1
latency:
  delay_ms: 30.0
  jitter_ms: 5.0
