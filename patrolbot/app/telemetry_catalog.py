"""What every telemetry stream and command is, for people: the source of docs/telemetry.md.

`STREAM_DOCS` says for each stream of `records.STREAMS` who publishes it, how often, and what
it means; `FIELD_DOCS` gives each schema's fields with units and frames (a key covers the
field it names and everything under it); `COMMAND_DOCS` the cmd/* keys with payloads and
replies. `markdown()` renders docs/telemetry.md, and tests/test_telemetry_doc.py checks that
every schema field is documented, that nothing documented is gone, and that the file is
the rendering — so the document cannot drift from the schemas.

    python -m patrolbot.app.telemetry_catalog > docs/telemetry.md
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from ..telemetry.records import COMMAND_SCHEMA, ROOT, STREAMS
from ..telemetry.schemas import _BODIES

TIME = "log time of the record (host clock; in lockstep the run's virtual clock), {sec, nsec} since the epoch"
DRIVER = "the driver: `patrolbot run` (its loop) and `patrolbot serve`"
RUN = "`patrolbot run`, and `patrolbot serve` during a cmd/run"
VIZ = "derived by `telemetry.viz.VizTracker` wherever the streams it reads are published"

STREAM_DOCS: dict[str, dict[str, str]] = {
    "state/pose": {"rate": "every SIP (10 Hz)", "by": DRIVER,
                   "what": "the robot's pose in `odom` (the shipped layout draws the robot body on "
                           "base_link instead, from state/tf: the same pose)"},
    "state/odom": {"rate": "every SIP (10 Hz)", "by": DRIVER,
                   "what": "pose, measured velocities and the pose source (SIP odometry or encoder ticks)"},
    "state/wheels": {"rate": "every SIP (10 Hz)", "by": DRIVER, "what": "wheel speeds, encoder ticks, stalls"},
    "state/battery": {"rate": "every SIP (10 Hz)", "by": DRIVER, "what": "battery voltage and charge"},
    "state/sip": {"rate": "every SIP (10 Hz)", "by": DRIVER,
                  "what": "the decoded SIP and its raw bytes (FLAGS bit 0 = motors on, bit 5 = e-stop pressed)"},
    "state/link": {"rate": "every SIP (10 Hz); serve: 1 Hz while no SIP arrives", "by": DRIVER,
                   "what": "link state and health counters (serve adds its command counters), and what the "
                           "driver's protective layer sees (the nearest echo in the path each way) and "
                           "decided (what limits the speed, a bumper latch)"},
    "state/info": {"rate": "once at start and after a reconnect; also a Zenoh queryable (get it any time); "
                           "re-sent to each Foxglove subscriber", "by": DRIVER,
                   "what": "identity, CONFIG packet, parameter set, software versions (serve: its limits in "
                           "params.service)"},
    "state/tf": {"rate": "every SIP (10 Hz)", "by": DRIVER, "what": "the transform odom -> base_link"},
    "state/sonar": {"rate": "every SIP that carries sonar readings (a real ring fires in sequence: a few a SIP; "
                            "the emulator in a map: all of them)", "by": DRIVER,
                    "what": "every transducer's latest range (kept 1 s) with its pose on the robot and its age"},
    "state/map_tf": {"rate": "every SIP while the robot's map pose is known", "by": DRIVER + " (on the emulator "
                             "in a map: from its ground truth; a real robot: `run --map-pose`, where it "
                             "stood at the start)",
                     "what": "the transform map -> odom: the robot's map pose composed with the inverse of its "
                             "odometry pose at the same instant"},
    "control/reference": {"rate": "every control cycle (10 Hz)", "by": RUN,
                          "what": "the reference the law used this cycle, in `odom`"},
    "control/error": {"rate": "every control cycle (10 Hz)", "by": RUN,
                      "what": "the tracking error in the robot frame (what Table II is computed from)"},
    "control/surfaces": {"rate": "every control cycle (10 Hz)", "by": RUN, "what": "the sliding surfaces"},
    "control/command": {"rate": "every control cycle (10 Hz)", "by": RUN,
                        "what": "what the controller commanded, and what the protective layer let out: "
                                "the limit (an obstacle in the path, a bumper) and its cause"},
    "control/timing": {"rate": "every control cycle (10 Hz)", "by": RUN, "what": "loop period and deadlines"},
    "control/summary": {"rate": "once, at the end of a run", "by": RUN,
                        "what": "the `patrolbot run --json` object (Table II metrics, outcome, timing, ...)"},
    "control/trajectory": {"rate": "1 Hz (record time) during a run, and once at its end", "by": VIZ,
                           "what": "what is tracked, how far along it the run is and the tracking errors so "
                                   "far; the last record has the run's result"},
    "sim/truth": {"rate": "every SIP during a run on the emulator; `patrolbot sim` with a Zenoh flag or "
                          "--foxglove: once per SIP period", "by": "`patrolbot run` on the emulator (in the "
                  "loop's odom frame, aligned at the start); `patrolbot sim` (the emulator's world frame)",
                  "what": "the emulator's ground truth"},
    "log": {"rate": "on events", "by": "`patrolbot serve` (refusals, runs, link events, the protective "
                                       "layer's limits); `patrolbot run` (the protective layer's limits, an "
                                       "obstacle's wait)",
            "what": "log lines (foxglove.Log)"},
    "viz/reference_path": {"rate": "when a run starts, then 1 Hz (record time) during it", "by": VIZ,
                           "what": "the whole reference, one pose per 5 cm, in `odom` (3D panel: a line)"},
    "viz/actual_path": {"rate": "first state, then 1 Hz (record time)", "by": VIZ,
                        "what": "the path driven (since the run started, for a run), one pose per 5 cm or "
                                "10°, the latest 2000"},
    "viz/truth_path": {"rate": "1 Hz (record time) while sim/truth arrives", "by": VIZ,
                       "what": "the path of the ground truth, as viz/actual_path"},
    "viz/reference_point": {"rate": "every control cycle (10 Hz)", "by": VIZ,
                            "what": "the reference pose now, in `odom`, as a marker 6 cm above the robot body"},
    "viz/truth": {"rate": "with every sim/truth", "by": VIZ,
                  "what": "the ground-truth pose, in `odom`, as a marker 10 cm above the robot body"},
    "viz/robot": {"rate": "first state, then 1 Hz (record time); re-sent to each Foxglove subscriber",
                  "by": VIZ, "what": "the robot's body to scale, its model's (state/info: the parameter "
                                     "file's RobotLength x RobotWidth x height and footprint; the "
                                     "PatrolBot's until it comes) locked to base_link, with a heading "
                                     "arrow on top (the measured pose) and its id beside it"},
    "viz/sonar": {"rate": "with every state/sonar", "by": DRIVER,
                  "what": "the sonar echoes (readings below the maximum range) as points in `base_link` (3D panel)"},
    "viz/bumpers": {"rate": "first state, on every change, then 1 Hz (record time); re-sent to each Foxglove "
                            "subscriber", "by": DRIVER,
                    "what": "the bump rings around the body, each segment red while pressed"},
    "viz/map": {"rate": "once, when the robot is in a map (latched: a Zenoh queryable, re-sent to each Foxglove "
                        "subscriber, at the start of a log)",
                "by": "`patrolbot run` and `serve` with a map (sim:// --map, or a scenario's world.map; `run "
                      "--map` for a real robot too); `patrolbot sim --map` for each robot",
                "what": "the map's walls and boxes in the frame `map` (3D panel)"},
    "viz/map_points": {"rate": "with viz/map, when the map has scan points (latched as viz/map)",
                       "by": "as viz/map", "what": "the map's scan points (DATA) in the frame `map`"},
}

_STAMP = {"timestamp": TIME}
_POSE = {"pose.position": "m, in `frame_id` (z = 0 on state/pose; the viz/ markers: above the robot body)",
         "pose.orientation": "quaternion; a rotation about z by the heading (+ counter-clockwise)"}
_POSES = {"poses[].position": "m, in `frame_id`", "poses[].orientation": "quaternion about z"}

FIELD_DOCS: dict[str, dict[str, str]] = {
    "foxglove.PoseInFrame": {**_STAMP, "frame_id": "`odom`", **_POSE},
    "foxglove.FrameTransforms": {
        "transforms[].timestamp": TIME, "transforms[].parent_frame_id": "`odom` (state/tf), `map` (state/map_tf)",
        "transforms[].child_frame_id": "`base_link` (state/tf), `odom` (state/map_tf)",
        "transforms[].translation": "m, the child frame's origin in the parent",
        "transforms[].rotation": "quaternion about z (the heading)"},
    "foxglove.PointCloud": {
        **_STAMP, "frame_id": "`base_link` (viz/sonar), `map` (viz/map_points)",
        "pose": "the cloud's origin in `frame_id`: identity", "point_stride": "bytes a point: 16 (viz/sonar), 12",
        "fields": "name, offset (bytes) and type (7 = float32) of each value of a point: x, y, z (m) and, in "
                  "viz/sonar, range (m)",
        "data": "the points, little-endian, base64"},
    "foxglove.PosesInFrame": {**_STAMP, "frame_id": "`odom`", **_POSES},
    "foxglove.SceneUpdate": {
        "deletions": "always empty (entities are replaced by id)",
        "entities[].timestamp": TIME,
        "entities[].frame_id": "`base_link` (viz/robot, viz/bumpers), `map` (viz/map)",
        "entities[].id": "`body` (viz/robot), `bumpers` (viz/bumpers), `map` (viz/map)",
        "entities[].lifetime": "0 = until replaced",
        "entities[].frame_locked": "true: moves with its frame",
        "entities[].metadata": "viz/robot: key `size_m`, the body size as text, `model`, the model's name "
                               "(subclass); viz/bumpers: `pressed`, the segments pressed ('front 2, 3', "
                               "'none'); viz/map: `source` (the file), `resolution_m` (its scan resolution), "
                               "`bounds_m` (xmin ymin xmax ymax), the counts `lines`, `points`, `boxes`",
        "entities[].arrows[]": "viz/robot: the heading arrow (the measured pose): 2 cm above the body, "
                               "reaching 25 cm past its front, orange (m; colour channels 0..1)",
        "entities[].cubes[]": "viz/robot: the body, size RobotLength x RobotWidth x height (the PatrolBot: "
                              "0.51 x 0.425 x 0.38 m), centred at half its height, ahead of base_link by "
                              "(RobotLengthFront - RobotLengthRear) / 2; viz/map: one per box (centre, yaw, "
                              "size; drawn 0.5 m tall); colour 0..1",
        "entities[].texts[]": "viz/robot: the robot id, 25 cm left of the body",
        "entities[].lines[]": "viz/robot: the footprint polygon (the parameter file's body.polygon_mm), a "
                              "line loop on the floor; viz/bumpers: an arc (type 0, a line strip) per bumper "
                              "segment around RobotRadius, red while pressed, green otherwise; viz/map: the "
                              "walls as one line list (type 2: points taken pairwise), m in `map`",
        "entities[].spheres[]": "empty", "entities[].cylinders[]": "empty",
        "entities[].triangles[]": "empty", "entities[].models[]": "empty"},
    "foxglove.Log": {**_STAMP, "level": "0 unknown, 1 debug, 2 info, 3 warning, 4 error, 5 fatal",
                     "message": "the text", "name": "logger (e.g. patrolbot.serve)", "file": "source file or ''",
                     "line": "source line or 0"},
    "patrolbot.Odometry": {
        **_STAMP, "frame_id": "`odom`", "body_frame_id": "`base_link`",
        "pose": "x, y m in odom; theta rad (-pi, pi], + counter-clockwise",
        "v": "m/s, measured forward speed", "omega": "rad/s, measured turn rate (+ ccw)",
        "pose_source": "`sip` (firmware odometry) or `encoder` (integrated encoder ticks)",
        "encoder_pose": "the encoder-tick pose (m, m, rad); left out without ENCODER packets"},
    "patrolbot.Wheels": {**_STAMP, "left_vel": "m/s", "right_vel": "m/s",
                         "left_ticks": "encoder count; left out when unknown",
                         "right_ticks": "encoder count; left out when unknown",
                         "left_stall": "stall bit", "right_stall": "stall bit",
                         "front_bumpers": "the front ring's segments, true while pressed (segment 0 the leftmost; "
                                          "stall/bumper word bit 9 + i)",
                         "rear_bumpers": "the rear ring's segments (segment 0 the right-hand end; bit 1 + i)"},
    "patrolbot.Battery": {**_STAMP, "voltage": "V (the real voltage when the SIP carries it)",
                          "state_of_charge": "%; left out when the robot does not report it",
                          "charge_state": "firmware charge state; left out when the robot does not report it"},
    "patrolbot.Sonar": {
        **_STAMP, "frame_id": "`base_link`", "min_range_m": "m, the closest a transducer reads",
        "max_range_m": "m, the farthest (a reading there is no echo)",
        "readings[].index": "the transducer's number (SIP order)", "readings[].range_m": "m, from the transducer",
        "readings[].echo": "false at the maximum range (nothing within it)",
        "readings[].age_s": "s since it was read (0: in this SIP)",
        "readings[].x": "m, the transducer on the robot (base_link)", "readings[].y": "m, base_link",
        "readings[].heading": "rad, the transducer's direction in base_link (+ counter-clockwise)"},
    "patrolbot.Sip": {**_STAMP, "ptype": "SIP type byte (0x32/0x33 moving/stopped)",
                      "fields": "the decoded fields in wire units (spec 4), e.g. flags, stall_bumpers, uctime, "
                                "sonar as [[index, range mm], ...]",
                      "hex": "the raw packet body"},
    "patrolbot.LinkHealth": {
        **_STAMP, "state": "connecting | connected | lost | closed",
        "counters": "numbers: sip_rate_hz (Hz), last_sip_age_s (s), sips, packets, checksum_errors, "
                    "dropped_bytes, reconnects, refused_commands, clipped_commands, missed_states, baud; serve "
                    "adds cmd_received, cmd_accepted, cmd_rejected, cmd_malformed, cmd_watchdog_stops",
        "protection": "the protective layer, when the publisher has one (left out otherwise)",
        "protection.enabled": "false with --protect off (or protection.enabled: false in the robot file)",
        "protection.limit": "what limited the last motion command: none | slow | stop | bumper | off",
        "protection.cause": "e.g. `obstacle 0.24 m ahead (sonar 3, 4)`, `front bumper 2 pressed: motors "
                            "disabled (enable them to go on)`; '' when nothing limits",
        "protection.latched": "true while a bumper contact holds the motors off (until cmd/enable)",
        "protection.clearance_m": "m, the stop distance from the body's outline",
        "protection.wanted_m_s": "m/s, the forward speed the last motion command asked for",
        "protection.allowed_m_s": "m/s, the forward speed that went out",
        "protection.ahead_m": "m, from the body's front to the nearest echo in its path ahead (left out: none)",
        "protection.ahead_sonar": "the transducers that see it",
        "protection.behind_m": "m, the same behind the body", "protection.behind_sonar": "their transducers"},
    "patrolbot.RobotInfo": {**_STAMP, "robot_id": "the id in every key", "identity": "name, class, subclass, "
                            "serial, lockstep, baud, ticks_mm", "config": "the CONFIG packet's fields; left out when the "
                            "robot sent none",
                            "params": "the robot parameter set (configs/robots/*.yaml); serve adds params.service "
                                      "{cmd_timeout_s, max_vel_mm_s, max_rotvel_deg_s}",
                            "versions": "software versions"},
    "patrolbot.Reference": {**_STAMP, "t": "s, trajectory time", "x": "m, odom", "y": "m, odom",
                            "theta": "rad, odom (unwrapped)", "v": "m/s, desired", "omega": "rad/s, desired"},
    "patrolbot.TrackingError": {**_STAMP, "xe": "m, along the robot's heading (robot frame)",
                                "ye": "m, to the robot's left (robot frame)", "theta_e": "rad, reference - robot"},
    "patrolbot.SlidingSurfaces": {**_STAMP, "s1": "first sliding surface (law units)",
                                  "s2": "second sliding surface (law units)"},
    "patrolbot.ControlCommand": {**_STAMP, "v": "m/s, commanded", "omega": "rad/s, commanded",
                                 "left_vel": "m/s, left wheel", "right_vel": "m/s, right wheel",
                                 "a_v": "m/s², the law's acceleration", "a_omega": "rad/s², the law's",
                                 "limit": "what the protective layer did to it: none | slow | stop | bumper | "
                                          "off",
                                 "limit_cause": "why, e.g. `obstacle 0.62 m ahead (sonar 3, 4)` ('' for none)",
                                 "v_sent": "m/s, the forward speed that went to the robot"},
    "patrolbot.LoopTiming": {**_STAMP, "period_s": "s, robot time since the last cycle",
                             "late": "cycles late so far", "missed": "cycles missed so far",
                             "sip_to_command_s": "s, SIP arrival to command sent; left out when unknown"},
    "patrolbot.TrajectoryProgress": {
        **_STAMP, "name": "trajectory name", "label": "its label", "controller": "the law",
        "duration_s": "s, the reference's length in time", "settle_s": "s tracked after it ends",
        "length_m": "m, path length", "t": "s, trajectory time now",
        "percent": "% of duration_s (100 once it ends)", "reference_distance_m": "m along the reference at t",
        "distance_m": "m driven since the run started", "state": "running | settling | finished",
        "metrics": "Table II of the tracking errors so far (control/error): max/RMS xe, ye (m), max θe (deg), "
                   "RMS θe (rad); in the last record the run's own figures, with convergence_s (s) when "
                   "the errors converged",
        "truth_metrics": "last record, on the emulator: the same against ground truth",
        "aborted": "last record: true if the run aborted", "reason": "last record: why it ended early, if it did"},
    "patrolbot.SimTruth": {**_STAMP, "sim_time_s": "s, emulator clock", "x": "m", "y": "m",
                           "theta": "rad (frame: see the stream)", "v": "m/s", "omega": "rad/s",
                           "map": "the true pose in the emulator's map (x m, y m, theta rad), only when it "
                                  "runs in one (`--map`, world.map)"},
    "patrolbot.RunSummary": {
        **_STAMP, "metrics": "Table II against the estimated pose: max/RMS xe, ye (m), max θe (deg), RMS θe "
                             "(rad), convergence_s (s; left out when the errors did not converge)",
        "truth_metrics": "the same against ground truth (emulator); left out without it",
        "aborted": "true if it aborted",
        "reason": "why it aborted; left out when there is no reason (an obstacle: `obstacle 0.24 m ahead "
                  "(sonar 3, 4)`, abort `obstacle`)",
        "protection": "what the protective layer did in the run: enabled, clearance_m, limited_cycles and "
                      "stopped_cycles, closest_m (the nearest echo in the path; left out: none), first and "
                      "last (the cause and the run time; left out: never limited), waits and waited_s "
                      "(--on-obstacle wait:S); left out in logs from before the layer"},
    "patrolbot.Command": {**_STAMP, "name": "command name",
                          "payload": "the payload as received, as compact JSON text (text that was not "
                                     "JSON: a JSON string)",
                          "accepted": "executed or refused", "reason": "why refused; left out when accepted"},
}

COMMAND_DOCS: list[tuple[str, str, str]] = [
    ("vel", '{"v": m/s, "w": rad/s}  (either may be left out: 0)',
     "streamed; the robot stops when no cmd/vel came for --cmd-timeout (0.5 s); beyond the limits "
     "(state/info params.service) it is refused, never clipped; refused during a trajectory run"),
    ("stop", "{}", "VEL 0 + RVEL 0; ends a trajectory run"),
    ("estop", "{}", "emergency stop (maximum deceleration); ends a trajectory run"),
    ("enable", '{"enable": true|false}', "motor power; false also stops and ends a run"),
    ("run", '{"trajectory": "fig5", "controller": "smc", "initial_error": [x m, y m, deg], "settle_s": 5, '
            '"on_obstacle": "abort"}',
     "a trajectory run on the service's robot (bundled names only; |x|, |y| <= 2 m, settle <= 30 s); an "
     "obstacle in the way ends it (`on_obstacle`: \"abort\") or stops it for up to S s (\"wait:S\")"),
    ("cancel", "{}", "ends a trajectory run (stopped safely)"),
]

# How the processes meet on Zenoh (docs/telemetry.md, "Many processes, one network"); the figures
# come from runs of real processes on loopback (tests/test_process_matrix.py is the lasting check).
NETWORK = [
    "## Many processes, one network",
    "",
    "Any number of patrolbot processes -- emulators, services, runs, replays, dashboards, teleop, `cmd` -- "
    "see each other's telemetry, liveliness tokens and queryables, whatever order they start in, and "
    "keep doing so while others come and go. How, per bundled Zenoh profile:",
    "",
    "| profile | each session | meets the others at |",
    "|---|---|---|",
    "| `default` (this machine only) | listens on a loopback port of its own (a free one, picked at "
    "start) and connects to the hub; gossip on, multicast off | the hub `tcp/127.0.0.1:7447`: whichever "
    "patrolbot process can bind it runs a small Zenoh router there (a second session in that process, "
    "declaring nothing). The router's gossip tells every session the others' ports, and they connect "
    "to each other directly, so a sample goes straight from its publisher to each subscriber. When the "
    "holder stops, every other process has been checking twice a second whether the port is free, and "
    "the first to find it free takes it over; sessions retry the hub at least every second and keep "
    "their direct links meanwhile (tests/test_process_matrix.py kills the holder and checks that no "
    "other stream pauses longer than such a reconnect, 1.5 s) |",
    "| `lan` | the same on every interface: a port of its own on `0.0.0.0` | the hub `tcp/0.0.0.0:7447` "
    "of each machine; to join another machine, add its hub to `connect` (the profile's comments show "
    "how), or give one tool `--zenoh-connect tcp/<host>:7447`: that machine's hub routes for it and "
    "tells it the endpoints of the processes there |",
    "| `secured` | the robot's service listens on `tls/0.0.0.0:7447`; every other session (viewers, "
    "operators, the tools on the robot PC itself) logs in to it as a client with a login of its own | "
    "the service itself: every command reaches it from the session of the user who sent it, so the "
    "access rules below see who sends what. One service per machine with this profile (a second one "
    "is refused: the port is in use) |",
    "| `ros2` | like an rmw_zenoh node: a port of its own, connects to `tcp/localhost:7447` | ROS 2's "
    "router `rmw_zenohd` (never held by patrolbot) |",
    "| endpoints given (`--zenoh-listen`, `--zenoh-connect`) | exactly those, nothing else | wherever it "
    "is told; no hub is held |",
    "",
    "ROS 2 nodes of rmw_zenoh fit in the default profile: `rmw_zenohd` on 7447 is a hub like ours (the "
    "patrolbot sessions connect to it as ROS 2 nodes do), and when a patrolbot process holds 7447 the "
    "ROS 2 nodes connect to that one. `rmw_zenohd` cannot start while another process holds 7447: "
    "start it first, or use the `ros2` profile. The serve ready line says what its session holds: its "
    "zenoh id, the endpoints it listens on, whether it holds the hub or joined it, and how many routers "
    "and peers it is connected to.",
    "",
    "Why this design: these were tried with real processes (3 and more, then the holder of 7447 killed, "
    "then newcomers, then alone a session configured as rmw_zenoh configures its nodes: peer, connect "
    "`tcp/localhost:7447`, listen `tcp/localhost:0`, gossip on, multicast off), using Zenoh's "
    "documented topologies:",
    "",
    "| design | 3 processes | holder of 7447 killed, newcomers | then only an rmw_zenoh-like node joins |",
    "|---|---|---|---|",
    "| peers, the first listens on 7447, the others connect, gossip off (the former default) | fails: "
    "two peers connected only through a third get none of each other's samples (peers do not route "
    "for peers) | fails | fails |",
    "| the same with gossip and a port per process | passes | passes (a newcomer binds 7447) | fails: "
    "nobody listens on 7447 until another patrolbot process starts |",
    "| peers with gossip that all keep retrying to listen on 7447 (Zenoh's listen retry) | passes | "
    "passes | passes; but a session that never got 7447 takes 10 s to close, with an error (Zenoh "
    "1.10 does not cancel a pending listen retry) |",
    "| clients behind one router (a separate `zenohd`) | passes | fails: nothing arrives until a "
    "router starts again; a daemon to install and keep running | - |",
    "| multicast scouting with a port per process | passes on loopback here | passes | fails (rmw_zenoh "
    "turns multicast off); sends multicast off the machine unless bound to `lo`, where not every system "
    "delivers it |",
    "| **peers with gossip and a port each, a router on 7447 held by whichever patrolbot process can** "
    "| passes | passes (the direct links stay up) | passes |",
    "",
    "The cost: the holder runs one more Zenoh session (a router), and every other process tries a bind "
    "of the hub port twice a second.",
    "",
]


def field_paths(schema: dict[str, Any], path: str = "") -> Iterator[str]:
    """Leaf field paths of a JSON schema body: `a.b`, `list[].c` (a free-form object is one leaf)."""
    kind = schema.get("type")
    if kind == "object" and schema.get("properties"):
        for key, sub in schema["properties"].items():
            yield from field_paths(sub, f"{path}.{key}" if path else key)
    elif kind == "array":
        yield from field_paths(schema.get("items", {}), path + "[]")
    else:
        yield path


def covers(doc_key: str, path: str) -> bool:
    """A documented key covers the field it names and the fields under it."""
    return path == doc_key or path.startswith(doc_key + ".") or path.startswith(doc_key + "[]")


def _schemas_in_order() -> list[str]:
    seen: list[str] = []
    for name in [*STREAMS.values(), COMMAND_SCHEMA]:
        if name not in seen:
            seen.append(name)
    return seen


def markdown() -> str:
    """docs/telemetry.md."""
    out = [
        "# Telemetry: keys, schemas, fields, rates, commands",
        "",
        "<!-- Generated from patrolbot/app/telemetry_catalog.py and patrolbot/telemetry/schemas.py by "
        "`python -m patrolbot.app.telemetry_catalog > docs/telemetry.md`; tests/test_telemetry_doc.py fails "
        "when this file and the schemas disagree. Do not edit by hand. -->",
        "",
        f"Every record is published under `{ROOT}/<robot>/<stream>`: that string is the Zenoh key, the MCAP "
        "topic and the Foxglove channel, and the payload is the same compact JSON (UTF-8) on all three. "
        "`<robot>` is the CONFIG serial lower-cased (the emulator's robots are `emu0001`, `emu0002`, ...) "
        "unless `--robot-id` is given; ids match `[a-z0-9_-]+`.",
        "",
        "Units are SI (m, rad, s, m/s, rad/s, V) unless a field says otherwise. Frames: `odom` is the "
        "odometry frame (x forward and y left of the robot's pose when the odometry started; a run anchors "
        "its reference in it), `base_link` is the robot (x forward, y left, z up), and the robot frame of "
        "the tracking errors is base_link; `map` is the frame of a map (docs/world.md), joined to `odom` by "
        "`state/map_tf` where the robot's map pose is known (map -> odom -> base_link, as REP 105 has it). "
        "Times `{sec, nsec}` are the record's log time.",
        "",
        "A field that a record cannot fill (no encoder ticks, no CONFIG packet, a figure not known yet) is "
        "left out of the payload, never written as null; the tables below say which fields may be missing. "
        "Every schema gives each field a single type and every object its `properties`, the form that "
        "Foxglove-compatible viewers (Foxglove, Lichtblick) read: a schema they cannot read would make them "
        "refuse the whole topic.",
        "",
        "## How it is carried",
        "",
        "| carrier | schema | delivery |",
        "|---|---|---|",
        "| Zenoh | encoding `application/json;<schema name>` | a declared publisher per key, congestion control "
        "DROP (replay: BLOCK); the caller only appends to a bounded in-process queue (1024, oldest dropped), "
        "so Zenoh never slows the control loop; `state/info`, `viz/map` and `viz/map_points` are also "
        "queryables (a `get` answers the latest: what a late joiner asks for); liveliness tokens "
        f"`{ROOT}/<robot>/alive/<process>` (driver, run, replay, emulator) |",
        "| MCAP (`--log`) | JSON message encoding, a `jsonschema` schema record named as below | every record, "
        "zstd chunks of at most 64 KiB closed at least every second; commands received by serve as "
        "`cmd/<name>` records (patrolbot.Command) for the audit trail |",
        "| Foxglove live view (`--foxglove`) | channel encoding `json`, schema encoding `jsonschema`, the same "
        "schema bytes as MCAP | sent only to subscribed clients, each with a queue of 1024 messages (oldest "
        "dropped when full); static topics are re-sent on subscribe; read-only (no client publishing) |",
        "",
        *NETWORK,
        "## Streams",
        "",
        "| key (after `patrolbot/<robot>/`) | schema | rate | published by | what |",
        "|---|---|---|---|---|",
    ]
    for stream, schema_name in STREAMS.items():
        d = STREAM_DOCS[stream]
        out.append(f"| `{stream}` | `{schema_name}` | {d['rate']} | {d['by']} | {d['what']} |")
    out += ["", "## Schemas and fields", "",
            "A field named with `[]` is in every element of an array; a row naming an object covers the "
            "fields under it.", ""]
    for name in _schemas_in_order():
        used = [s for s, n in STREAMS.items() if n == name] or ["cmd/<name> (MCAP audit only)"]
        out += [f"### `{name}`", "", "streams: " + ", ".join(f"`{s}`" for s in used), "",
                "| field | units, frame, meaning |", "|---|---|"]
        for key, text in FIELD_DOCS[name].items():
            out.append(f"| `{key}` | {text} |")
        out.append("")
    out += [
        "## Commands (to `patrolbot serve`)",
        "",
        f"Key `{ROOT}/<robot>/cmd/<name>`, payload a JSON object (at most 4096 bytes). Send it with a put "
        "(no answer), or with a get carrying the payload: the service replies on the same key with "
        '`{"command": name, "ok": true, "reason": null, "kind": null}`, or replies with an error whose '
        'payload is `{"command": name, "ok": false, "reason": "...", "kind": "malformed" | "rejected"}`. '
        "Every command is validated completely before anything reaches the robot; refusals are counted in "
        "`state/link` (cmd_rejected, cmd_malformed) and explained on `log`. With the `secured` Zenoh profile "
        "only the `operator` user may put or get `cmd/**`.",
        "",
        "| command | payload | what it does |",
        "|---|---|---|",
    ]
    for name, payload, what in COMMAND_DOCS:
        out.append(f"| `cmd/{name}` | `{payload}` | {what} |")
    out += ["", "Examples of a program using all this: `examples/` (README, \"A program that uses the "
            "telemetry\").", ""]
    return "\n".join(out)


def check() -> list[str]:
    """Problems between the schemas and the documentation (empty: they agree)."""
    problems = []
    for stream in STREAMS:
        if stream not in STREAM_DOCS:
            problems.append(f"stream {stream} is not documented")
    for stream in STREAM_DOCS:
        if stream not in STREAMS:
            problems.append(f"documented stream {stream} does not exist")
    for name in _schemas_in_order():
        docs = FIELD_DOCS.get(name)
        if docs is None:
            problems.append(f"schema {name} is not documented")
            continue
        paths = list(field_paths(_BODIES[name]))
        for p in paths:
            if not any(covers(k, p) for k in docs):
                problems.append(f"{name}: field {p} is not documented")
        for k in docs:
            if not any(covers(k, p) for p in paths):
                problems.append(f"{name}: documented field {k} is not in the schema")
    for name in FIELD_DOCS:
        if name not in _schemas_in_order():
            problems.append(f"documented schema {name} is not used")
    return problems


if __name__ == "__main__":  # pragma: no cover
    import sys

    sys.stdout.write(markdown())
