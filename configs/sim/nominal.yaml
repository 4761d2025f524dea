# Nominal PatrolBot: the paper's Table I robot, ideal wheels and ground, no latency, no faults.
# Condition C0 of the benchmark (controller-notes.md 5.2). Every other scenario differs from it
# only in the keys it sets.
name: nominal
description: "Table I robot, ideal sensors and ground, no latency"
