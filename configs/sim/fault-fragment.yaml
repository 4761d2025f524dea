# Link fault: everything the robot sends is cut into random chunks of 1 to 7 bytes, each written
# separately, so packets arrive split across reads at arbitrary points.
name: fault-fragment
description: "server->client bytes in random 1..7-byte chunks"
seed: 6
faults:
  fragment_bytes: 7
  fragment_min_bytes: 1
