"""The body against the map inside the plant's integration: the robot stops at contact, never passes.

`ContactGuard.run(plant, n)` integrates n steps as `Plant._run` does, in chunks, and decides per
chunk how much care it needs:

* free: the body is farther from everything than any of its points can travel in the chunk (a hard
  bound from the speeds now and the torque limit: the wheels cannot accelerate faster than that).
  The chunk runs as it would without a map: the same numbers, at no cost but a distance test;
* near: the chunk runs, and the arc through its end poses is swept with a body grown by 5 mm
  (`travel_limit`, exact); when that touches something, the chunk is rolled back and run again up
  to the contact, then a step at a time with the true body, and the robot stops at the contact
  pose exactly: wheels stopped, the odometry counting only the part of the step it drove;
* pushing: resting against an obstacle with the setpoints driving into it, the wheels are held
  (both blocked, as a stall): the PI loops saturate and the stall bits follow (scenario
  `drive.stall_time_s`), as on a robot pushing a wall.

Only motion into an obstacle stops (`travel_limit`), so a robot at a wall may back off or turn
away. A push (scenario `pushes`) that would shove the body into something is cancelled for that
step. The contacts are kept for the bump ring (`take_contacts`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from patrolbot.world import Body, Pose, World, overlaps, travel_limit
from patrolbot.world.geometry import point_segment_distance

from .plant import ROT_HEAD, TRANS_MOVE, Plant

CHUNK = 50  # steps a free chunk may span (100 ms at the usual 2 ms step)
NEAR_CHUNK = 25  # a speculative chunk near an obstacle (the arc through its ends is swept)
GROW_M = 0.005  # the swept body is grown by this much: the path of a chunk is not quite an arc
LOOK_M = 0.5  # how far the clearance is measured (beyond: "at least this far")
REFRESH_EVERY = 4  # near an obstacle, measure the clearance again after this many chunks
SAFETY = 1.1  # on the bound of how far a body point can travel


def grown(body: Body, by_m: float) -> tuple[Body, float]:
    """The body scaled about its centre so that every edge moves out by at least `by_m` (for a convex
    polygon, as every robot's of the family is), and the most any point moves out (the grown body
    lies within that distance of the body)."""
    pts = body.points
    nrm = body.normals
    # the distance from the centre to each edge's line (the polygon contains the centre)
    h = min(float(pts[i, 0] * nrm[i, 0] + pts[i, 1] * nrm[i, 1]) for i in range(len(pts)))
    s = 1.0 + by_m / max(h, 1e-3)
    return Body(tuple((float(x) * s, float(y) * s) for x, y in pts)), body.radius * (s - 1.0)


class ContactGuard:
    """Keeps one robot's body (its parameter file's polygon) out of the walls, boxes and points of a
    shared `World`; one per robot, used by its plant's integration."""

    def __init__(self, world: World, body: Body) -> None:
        self.world = world
        self.body = body
        self.big, self.big_reach = grown(body, GROW_M)
        self.radius = body.radius
        self.reset()

    def reset(self) -> None:
        """Forget what was measured (power-on, a pose set from outside)."""
        self.budget = 0.0  # m: every body point may travel this far before anything can be touched
        self._acc: float | None = None  # the reach's acceleration term (m/s^2), from the plant
        self._varies, self._slip = False, 1.0
        self._skip = 0  # chunks to go before the clearance is measured again
        self.big_clear = False  # the grown body is known to be clear of everything here
        self.touch: Pose | None = None  # the pose of the last contact, while the body has not moved
        # the last "pushing" answer: ((contact pose, setpoints, goal), steps, body point)
        self._pushed: tuple[tuple[Pose, tuple[float, float], tuple[float, float]], int,
                            tuple[float, float] | None] | None = None
        self._contacts: list[tuple[float, float]] = []  # body points touched since take_contacts
        self.contacts = 0  # how many times the body stopped at an obstacle (tests, telemetry)

    def moved(self) -> None:
        """The pose was set from outside (SIM_SET_POSE, SIM_RESET)."""
        self.budget = 0.0
        self._skip = 0
        self.big_clear = False
        self.touch = None

    def take_contacts(self) -> list[tuple[float, float]]:
        """The body points (robot frame, m) that touched since the last call."""
        out, self._contacts = self._contacts, []
        return out

    # ------------------------------------------------------------------------- the integration
    def run(self, p: Plant, n: int) -> None:
        """Integrate n steps of the plant, stopping the body at the first contact."""
        h = p.dt
        while n > 0:
            k = min(n, CHUNK)
            if p.at_rest() and p._targets_idle() and not p._disturbed(p.t, p.t + k * h):
                p._run(k)  # nothing can move
                n -= k
                continue
            pin = self._pushing(p, k) if self.touch is not None else 0
            if pin:
                self._pinned(p, pin)
                n -= pin
                continue
            x0, y0, th0 = p.x, p.y, p.th
            k = self._free_steps(p, k)  # (self.budget: the clearance here, measured afresh if need be)
            if k:
                clear = self.budget
                p._run(k)
                n -= k
                # what is left: every body point ends at most |dc| + R |dth| from where it started
                self.budget = clear - math.hypot(p.x - x0, p.y - y0) - self.radius * abs(p.th - th0)
                self.big_clear = self.budget >= self.big_reach
                continue
            k = min(n, NEAR_CHUNK)
            self._near(p, k)
            n -= k

    def _reach(self, p: Plant, t: float) -> float:
        """A bound (m) on how far any point of the body can travel in t seconds from now."""
        r = self.radius
        if self._acc is None or self._varies:
            rmin = min(p.r_left, p.r_right)
            force = 2.0 * p.torque_limit / rmin  # both wheels at the torque limit (friction only brakes)
            a_v = force * p._alpha * p.r_nom
            a_w = p.l_true * force * p._beta * p.r_nom / p.l_nom
            self._varies = p.scenario.uncertainty.varies
            grow = 1.5 if self._varies else 1.0  # alpha and beta change during the chunk
            sigma = p.scenario.slip.sigma  # the contact slips by a random fraction per wheel: 5 sigma
            self._slip = 1.0 + 5.0 * sigma * (1.0 + r / p.l_true) if sigma else 1.0
            self._acc = grow * (a_v + r * a_w)
        d = ((abs(p.v) + r * abs(p.w)) * t + 0.5 * self._acc * t * t) * self._slip
        pushes = p.scenario.pushes
        if pushes:
            for push in pushes:
                if push.at_s < p.t + t and push.at_s + push.duration_s > p.t:
                    d += abs(push.lateral_m_s) * t
        return SAFETY * d + 1e-6

    def _free_steps(self, p: Plant, k: int) -> int:
        """The most steps (k, k/2, ..., 1) that cannot reach anything from here; 0 when even one might.
        What is left of the clearance is used up first; it is measured again only when not even one
        step fits in it."""
        h = p.dt
        for attempt in range(2):
            j = k
            while j >= 1:
                need = self._reach(p, j * h)
                if self.budget >= need:
                    return j
                j //= 2
            if attempt or self._skip > 0:
                break
            self._measure(p)
        self._skip -= 1
        return 0

    def _measure(self, p: Plant) -> None:
        """The clearance of the body now: the grid's free radius first (cheap), else the exact
        distance to the nearest obstacle within LOOK_M."""
        w = self.world
        g = w.free_radius(p.x, p.y) - self.radius - w.point_radius
        if g >= LOOK_M:
            self.budget = g
            return
        self.budget = self._clearance(p)
        self.big_clear = self.budget >= self.big_reach
        if self.budget < self._reach(p, p.dt):
            self._skip = REFRESH_EVERY  # against something: the next chunks go the careful way

    def _clearance(self, p: Plant) -> float:
        """The distance from the body to the nearest obstacle (m), or LOOK_M when it is farther.

        The body never overlaps anything (that is what this guard keeps), so the distance is the
        least of the corners' to the walls, the wall ends' to the edges and the points' to the edges:
        no crossing tests, a few array operations on what lies within reach."""
        w = self.world
        reach = self.radius + LOOK_M + w.point_radius
        segs, pts = w.near(p.x - reach, p.y - reach, p.x + reach, p.y + reach)
        if not len(segs) and not len(pts):
            return LOOK_M
        poly = self.body.at(Pose(p.x, p.y, p.th))
        ax, ay = poly[:, 0], poly[:, 1]
        bx, by = np.roll(ax, -1), np.roll(ay, -1)
        best = LOOK_M
        # the wall ends and the points against the body's edges in one call (each array operation
        # costs more than the arithmetic on these few hundred pairs); the points less their radius
        near = np.take(w.points, pts, axis=0) if len(pts) else np.zeros((0, 2))
        if len(segs):
            seg = np.take(w.segments, segs, axis=0)
            corner = point_segment_distance(ax[:, None], ay[:, None], seg[:, 0], seg[:, 1], seg[:, 2],
                                            seg[:, 3])
            best = min(best, float(corner.min()))
            near = np.concatenate((seg[:, 0:2], seg[:, 2:4], near))
        d = point_segment_distance(near[:, 0:1], near[:, 1:2], ax, ay, bx, by).min(axis=1)
        n_ends = 2 * len(segs)
        if n_ends:
            best = min(best, float(d[:n_ends].min()))
        if len(d) > n_ends:
            best = min(best, float(d[n_ends:].min()) - w.point_radius)
        return max(best, 0.0)

    # ------------------------------------------------------------------------- near an obstacle
    def _near(self, p: Plant, k: int) -> None:
        """k steps near an obstacle: speculatively, the arc through the chunk's ends swept with the
        grown body (its margin covers how far a chunk's path strays from that arc); on a touch, again
        up to it and then step by step to the contact. Within the margin of something, step by step."""
        h = p.dt
        self.budget = 0.0  # what was measured does not follow this chunk's motion
        if not self.big_clear:
            self.big_clear = self._clearance(p) >= self.big_reach
        ahead = 0
        if self.big_clear:
            pose0 = Pose(p.x, p.y, p.th)
            saved = self._save(p)
            p._run(k)
            hit = self._sweep(pose0, Pose(p.x, p.y, p.th), k * h, self.big)
            if hit is None:  # the grown body is clear at the end pose too
                self.touch = None
                return
            self._restore(p, saved)
            ahead = max(0, min(k, int(hit / h) - 1))  # whole steps surely before the grown body's touch
            if ahead:
                p._run(ahead)
            self.touch = None
        self.big_clear = False
        for i in range(ahead, k):
            if self._step(p):
                if k - i - 1 > 0:
                    self.run(p, k - i - 1)  # the rest of the chunk: pushing, or backing away
                return

    def _sweep(self, a: Pose, b: Pose, t: float, body: Body) -> float | None:
        """When (s) `body` sweeping the arc from pose a to pose b over t seconds first touches
        something; None when it never does."""
        dth = b.theta - a.theta
        dx, dy = b.x - a.x, b.y - a.y
        chord = math.hypot(dx, dy)
        if chord < 1e-12 and abs(dth) < 1e-12:
            return None
        mid = a.theta + 0.5 * dth
        sign = 1.0 if dx * math.cos(mid) + dy * math.sin(mid) >= 0.0 else -1.0
        w = dth / t
        half = 0.5 * abs(dth)
        length = chord if half < 1e-9 else chord * half / math.sin(half)
        tl = travel_limit(self.world, body, a, sign * length / t, w, t)
        return None if tl.contact is None else tl.time_s

    def _step(self, p: Plant) -> bool:
        """One integration step with the true body; True if it ended in contact (the body stopped)."""
        h = p.dt
        x0, y0, th0 = p.x, p.y, p.th
        odo0 = (p.ox, p.oy, p.oth, p.os, p.enc_left, p.enc_right)
        pushed = p._disturbed(p.t, p.t + h)
        p._run(1)
        pose0 = Pose(x0, y0, th0)
        if pushed:  # a shove moves the body sideways, which travel_limit does not follow
            if overlaps(self.world, self.body, Pose(p.x, p.y, p.th)):
                self._stop(p, pose0, 0.0, odo0, None)
                return True
            return False
        tl = travel_limit(self.world, self.body, pose0, p.truth_v, p.truth_w, h)
        if tl.contact is None:
            if (p.x, p.y, p.th) != (x0, y0, th0):
                self.touch = None
            return False
        self._stop(p, pose0.moved(p.truth_v, p.truth_w, tl.time_s), tl.time_s / h, odo0, tl.contact.body)
        return True

    def _stop(self, p: Plant, at: Pose, frac: float, odo0: tuple[float, ...],
              point: tuple[float, float] | None) -> None:
        """The body stops at `at` (the contact), having driven `frac` of the last step: the wheels
        stop with it, so the odometry and the encoders count only that part."""
        p.x, p.y, p.th = at.x, at.y, at.theta
        ox, oy, oth, os_, el, er = odo0
        p.ox += (frac - 1.0) * (p.ox - ox)
        p.oy += (frac - 1.0) * (p.oy - oy)
        p.oth += (frac - 1.0) * (p.oth - oth)
        p.os += (frac - 1.0) * (p.os - os_)
        p.enc_left += (frac - 1.0) * (p.enc_left - el)
        p.enc_right += (frac - 1.0) * (p.enc_right - er)
        p.v = p.w = 0.0
        p.truth_v = p.truth_w = 0.0
        self.touch = at
        self.budget = 0.0
        self.big_clear = False
        self.contacts += 1
        if point is not None:
            self._contacts.append(point)

    # ------------------------------------------------------------------------- pushing
    def _pushing(self, p: Plant, k: int) -> int:
        """At the contact pose, for how many of the k steps the wheels push into the obstacle: all of
        them when the setpoints and what they ramp to both drive into it, a few when only the
        setpoints do (then they are looked at again), none when the setpoints drive away."""
        t = self.touch
        assert t is not None
        if (p.x, p.y, p.th) != (t.x, t.y, t.theta):
            self.touch = None
            return 0
        sp, goal = (p.sp_v, p.sp_w), _target(p)
        if sp == (0.0, 0.0) and goal == (0.0, 0.0):
            return 0
        key = (t, sp, goal)
        if self._pushed is None or self._pushed[0] != key:  # unless the same as the chunk before
            self._pushed = (key, *self._pushing_at(t, sp, goal, p.dt))
        _, steps, point = self._pushed
        if steps and point is not None:
            self._contacts.append(point)
        return min(k, steps)

    def _pushing_at(self, t: Pose, sp: tuple[float, float], goal: tuple[float, float],
                    h: float) -> tuple[int, tuple[float, float] | None]:
        """(steps to hold the wheels, the body point pressed) for these setpoints at contact pose t."""
        steps, point = CHUNK, None
        for v, w in {sp, goal} - {(0.0, 0.0)}:
            tl = travel_limit(self.world, self.body, t, v, w, h)
            if tl.contact is None or tl.time_s > 1e-9:
                if (v, w) == sp:
                    return 0, None  # the wheels drive away (or along) now
                steps = 5  # they push now, but ramp towards a motion that frees them
            else:
                point = tl.contact.body
        return steps, point

    def _pinned(self, p: Plant, k: int) -> None:
        """k steps with the body held at the obstacle: both wheels blocked, the motors pushing."""
        p.pinned = True
        try:
            p._run(k)
        finally:
            p.pinned = False
        p.x, p.y, p.th = self.touch.x, self.touch.y, self.touch.theta  # type: ignore[union-attr]

    # ------------------------------------------------------------------------- roll back
    @staticmethod
    def _save(p: Plant) -> tuple[dict[str, Any], Any, Any]:
        slip = p._rng_slip.getstate() if p.scenario.slip.sigma else None
        odo = p._rng_odo.getstate() if p.odo_noise is not None else None
        return dict(p.__dict__), slip, odo

    @staticmethod
    def _restore(p: Plant, saved: tuple[dict[str, Any], Any, Any]) -> None:
        state, slip, odo = saved
        p.__dict__.update(state)
        if slip is not None:
            p._rng_slip.setstate(slip)
        if odo is not None:
            p._rng_odo.setstate(odo)


def _target(p: Plant) -> tuple[float, float]:
    """Where the firmware's setpoints ramp to (m/s, rad/s): the velocity targets, or the direction of
    a MOVE / HEAD goal at its speed; nothing while the motors are off or the watchdog holds them."""
    if p.halted or not p.motors_enabled:
        return 0.0, 0.0
    v, w = p.target_v, p.target_w
    if p.trans_mode == TRANS_MOVE:
        rem = p.move_goal - p.os
        v = math.copysign(p.move_speed, rem) if rem else 0.0
    if p.rot_mode == ROT_HEAD:
        rem = p.head_goal - p.oth
        w = math.copysign(p.head_speed, rem) if rem else 0.0
    return v, w
