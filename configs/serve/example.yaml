# patrolbot serve --config NAME|FILE: the service's settings in one file (docs/robot-pc.md).
#
# Copy it to the robot PC and edit it there:
#   patrolbot configs show serve/example | sudo tee /etc/patrolbot/serve/robot.yaml
# The systemd unit runs `patrolbot serve --config robot`, i.e. /etc/patrolbot/serve/robot.yaml.
#
# Every key is optional; a key left out takes the command-line default. A flag given on the
# command line beside --config wins over the file (e.g. `--log-level INFO`, `--cmd-timeout 1`).
# Units: as on the command line -- seconds, speeds in mm/s and deg/s (ARCOS's units).
# Unknown keys, wrong types and out-of-range values are refused with one line (exit 78).

robot: /dev/serial/by-id/usb-FTDI_FT232R_USB_UART_XXXXXXXX-if00-port0   # ROBOT (any robot string)
robot_params: null         # --robot-params: a model, a file name or a path (null: chosen by the subclass)
baud: null                 # --baud: serial baud rate to start at (null: 9600, or the string's ?baud=)
robot_id: null             # --robot-id (null: the CONFIG serial, lower-cased)
pose_source: sip           # --pose-source: sip | encoder
connect_timeout_s: 10      # --timeout: one connect attempt gives up after this long (then retried)
link_timeout_s: 0.5        # --link-timeout: no SIP for this long is a lost link
reconnect_max_s: 5         # --reconnect-max: longest wait between two reconnection attempts

# commands (patrolbot/<robot>/cmd/...): limits tighter than the robot's own, and the cmd/vel watchdog
max_vel_mm_s: null         # --max-vel: refuse cmd/vel faster than this (null: the robot's TransVelMax)
max_rotvel_deg_s: null     # --max-rotvel: ... turning faster than this (null: the robot's RotVelMax)
cmd_timeout_s: 0.5         # --cmd-timeout: stop when cmd/vel has been silent this long (0: off)

# the protective layer (every command: cmd/vel, cmd/run, the ROS 2 cmd_vel): slow down near an
# obstacle the sonar sees in the path, stop at the clearance; a bumper stops and disables the motors
protect: null              # --protect: on | off (null: the robot file's protection.enabled, on)
clearance_m: null          # --clearance: stop this far from an obstacle, m (null: the robot file's, 0.25)

# the MCAP log: a folder gets serve-YYYYmmdd-HHMMSS.mcap per start (the folder must exist)
log: /var/lib/patrolbot/   # --log (null: no log)
log_format: json           # --log-format: json | ros2 | both

zenoh:
  config: robot            # --zenoh-config: a profile name (/etc/patrolbot/zenoh/robot.yaml|.json5) or a file
  connect: []              # --zenoh-connect endpoints (given: they replace the profile's endpoints)
  listen: []               # --zenoh-listen endpoints (a port in use: exit 69)
  mode: null               # --zenoh-mode: peer | client | router (null: the profile's)
  enabled: true            # false = --no-zenoh

foxglove: null             # --foxglove [HOST:]PORT: a Foxglove live view (extra patrolbot[foxglove])

# ---- ROS 2 -------------------------------------------------------------------------------------
# The `ros2:` section (docs/ros2.md; needs the extra patrolbot[ros2]): the keys of
# patrolbot.ros2.options.Ros2Options. --ros2, --ros2-domain, --ros2-namespace and --ros2-cmd-vel
# on the command line win over these.
ros2:
  enabled: false           # --ros2: also appear as the ROS 2 node /<robot>/patrolbot (rmw_zenoh)
  domain: null             # --ros2-domain (null: $ROS_DOMAIN_ID, else 0)
  namespace: null          # --ros2-namespace (null: /<robot id>)
  cmd_vel_type: twist      # --ros2-cmd-vel: twist | twist_stamped
