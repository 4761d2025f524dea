# patrolbot LAN profile for the robot PC: a peer that listens on every interface, port 7447.
#
# Dashboards on other machines connect with
#   patrolbot dashboard --zenoh-connect tcp/<robot-ip>:7447
# Multicast scouting stays off (flaky over Wi-Fi, and it announces the robot to everyone);
# peers find each other only through the endpoints given here or on the command line.
# Anyone on the network can read AND command the robot with this profile: on a shared network
# use secured.json5 (user/password, access control, TLS) instead.
mode: peer
listen:
  endpoints: ["tcp/0.0.0.0:7447"]
scouting:
  multicast:
    enabled: false
  gossip:
    enabled: false
transport:
  shared_memory:
    enabled: false   # our records are small: zenoh's shared-memory timers woke ~20 times a second (bench cycle)
