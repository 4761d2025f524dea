# Link fault: 1 % of the packets the robot sends get one byte flipped (a noisy serial line). The
# client's checksum rejects them and resynchronises on the next FA FB header.
name: fault-corrupt
description: "1 % of server->client packets with one corrupted byte"
seed: 6
faults:
  corrupt_pct: 1.0
