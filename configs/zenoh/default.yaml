# patrolbot default Zenoh session: loopback only, no discovery traffic on the network.
#
# Every patrolbot process on this machine tries to listen on 127.0.0.1:7447 and to connect to it:
# the first one to start (normally `patrolbot serve` or `run`) owns the port, the others connect
# to it. Nothing leaves the machine. A listen or connect failure is not fatal (the session keeps
# retrying in the background), so any start order works.
#
# Giving --zenoh-listen or --zenoh-connect replaces BOTH endpoint lists below with exactly what
# was given. Use lan.yaml (or your own file via --zenoh-config / $ZENOH_CONFIG) to reach other
# machines.
mode: peer
listen:
  endpoints: ["tcp/127.0.0.1:7447"]
  exit_on_failure: false
connect:
  endpoints: ["tcp/127.0.0.1:7447"]
  exit_on_failure: false
scouting:
  multicast:
    enabled: false   # no UDP multicast off the box (and none in CI)
  gossip:
    enabled: false
transport:
  shared_memory:
    enabled: false   # our records are small: zenoh's shared-memory timers woke ~20 times a second (bench cycle)
