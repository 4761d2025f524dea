# Benchmark T3 (controller-notes.md 1.3): x = A sin(Wt), y = (A/2) sin(2Wt), A 1.5 m, period 40 s.
# It starts at the crossing, moving at 0.33 m/s; start_pose turns it so it begins heading +x.
kind: figure8
label: "figure-eight A 1.5 m, period 40 s"
amplitude: 1.5        # m
period: 40.0          # s
laps: 1
ramp_time: 0.0        # s
start_pose: [0.0, 0.0, 0.0]   # x m, y m, heading deg of the first reference pose
limits: {v_max: 0.4, a_max: 0.25, j_max: 0.5, a_lat_max: 0.3, w_max: 0.8}
