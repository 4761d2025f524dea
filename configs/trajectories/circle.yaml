# Benchmark T2 (controller-notes.md 1.3): R 1.5 m at a constant 0.4 m/s, one lap (23.6 s),
# starting at (0, 0) heading +x and turning left. The reference starts already moving.
kind: circle
label: "circle R 1.5 m, 0.4 m/s, one lap"
radius: 1.5           # m
speed: 0.4            # m/s
laps: 1
direction: ccw        # ccw (left) or cw
ramp_time: 0.0        # s; > 0 ramps the speed up from and down to rest (smoothstep)
limits: {v_max: 0.4, a_max: 0.25, j_max: 0.5, a_lat_max: 0.3, w_max: 0.8}
