"""Where perceived bodies turn back, learnt over one episode from the observations alone.

Bodies that patrol a segment turn back at its ends, which a constant-velocity prediction
cannot foresee. :class:`TurnMemory` follows the perceived bodies from step to step (nearest
predicted position of a body of the same radius, within a gate), records the point where a
followed body's velocity reversed, and gives, for every body of the current observation,
how far it will go along its velocity before it reaches a turn point it was seen to turn at,
and how far behind it its other one lies. Those distances feed the conflict and wait tests
of :mod:`dpf_gym.planning.obstacles` (``obstacles_turn_cm``), which then predict the body
turning there. The agent sees nothing but its observations: the memory is its own record of
them, kept for one episode.

Every operation is on arrays of the (at most ``K``, eight here) perceived bodies and their
tracks; no per-cell or per-beam loop.
"""

from __future__ import annotations

import numpy as np

__all__ = ["TurnMemory"]

#: turn points kept per body
_SLOTS = 4


class TurnMemory:
    """Tracks of the perceived bodies and the points where each was seen to turn back.

    Args:
        control_dt_s: the robot's control period (s).
        gate_cm: how far an observed body may lie from a track's predicted position and
            still continue it, on top of twice the distance the body covers meanwhile (a
            reversal within the step moves it by up to that much).
        stale_s: a track unseen for longer is no longer continued (a new one starts).
        reverse_cos: a step is a turn back when the cosine between the track's velocity and
            the new one is below this.
        min_speed_cm_s: slower velocities have no direction to reverse.
        lateral_cm: a turn point counts for a body when it lies within this of the body's
            line of motion.
        merge_cm: a new turn point this close to a known one of the same body replaces it.
    """

    def __init__(
        self,
        control_dt_s: float,
        gate_cm: float = 3.0,
        stale_s: float = 3.0,
        reverse_cos: float = -0.8,
        min_speed_cm_s: float = 0.5,
        lateral_cm: float = 3.0,
        merge_cm: float = 4.0,
    ) -> None:
        self.dt = float(control_dt_s)
        self.gate_cm = gate_cm
        self.stale_s = stale_s
        self.reverse_cos = reverse_cos
        self.min_speed = min_speed_cm_s
        self.lateral_cm = lateral_cm
        self.merge_cm = merge_cm
        self.time_s = 0.0
        self.pos = np.zeros((0, 2))
        self.vel = np.zeros((0, 2))
        self.radius = np.zeros(0)
        self.seen_s = np.zeros(0)
        self.turns = np.full((0, _SLOTS, 2), np.nan)
        self.turns_seen = 0  # turn points recorded this episode

    def observe(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        """Update the tracks with this step's observation; return its ``(K, 2)`` turn
        distances: along each body's velocity to the nearest turn point ahead, and back to
        the nearest behind (inf where none is known, and for the unperceived rows)."""
        self.time_s += self.dt
        mask = observation["obstacles_mask"] > 0.5
        out = np.full((mask.shape[0], 2), np.inf)
        rows = np.flatnonzero(mask)
        if rows.size == 0:
            return out
        position = observation["position"] + observation["obstacles_rel_pos"][rows]
        velocity = np.asarray(observation["obstacles_vel"][rows], dtype=np.float64)
        radius = np.asarray(observation["obstacles_radius"][rows], dtype=np.float64)
        track = self._associate(position, velocity, radius)
        out[rows] = self._distances(track, position, velocity)
        return out

    def _associate(self, position, velocity, radius) -> np.ndarray:
        """The track of every observed body (new tracks for the unmatched ones), the turns
        they just made recorded, the tracks moved on."""
        m = len(position)
        track = np.full(m, -1)
        if len(self.radius):
            age = self.time_s - self.seen_s
            predicted = self.pos + self.vel * age[:, None]
            gap = np.linalg.norm(position[:, None, :] - predicted[None, :, :], axis=2)
            speed = np.maximum(
                np.linalg.norm(velocity, axis=1)[:, None], np.linalg.norm(self.vel, axis=1)[None]
            )
            gate = self.gate_cm + 2.0 * speed * age[None, :]
            gap[(gap > gate) | (np.abs(radius[:, None] - self.radius[None]) > 0.5)] = np.inf
            gap[:, age > self.stale_s] = np.inf
            best = np.argmin(gap, axis=1)
            dist = gap[np.arange(m), best]
            # one observed body per track: the nearest keeps it
            order = np.argsort(dist, kind="stable")
            _, first = np.unique(best[order], return_index=True)
            keep = order[first]
            keep = keep[np.isfinite(dist[keep])]
            track[keep] = best[keep]
            if keep.size:
                self._record_turns(track[keep], position[keep], velocity[keep])
        new = np.flatnonzero(track < 0)
        if new.size:
            start = len(self.radius)
            self.pos = np.concatenate([self.pos, position[new]])
            self.vel = np.concatenate([self.vel, velocity[new]])
            self.radius = np.concatenate([self.radius, radius[new]])
            self.seen_s = np.concatenate([self.seen_s, np.full(new.size, self.time_s)])
            self.turns = np.concatenate([self.turns, np.full((new.size, _SLOTS, 2), np.nan)])
            track[new] = np.arange(start, start + new.size)
        self.pos[track] = position
        self.vel[track] = velocity
        self.seen_s[track] = self.time_s
        return track

    def _record_turns(self, tracks, position, velocity) -> None:
        old_v = self.vel[tracks]
        old_speed = np.linalg.norm(old_v, axis=1)
        new_speed = np.linalg.norm(velocity, axis=1)
        moving = (old_speed > self.min_speed) & (new_speed > self.min_speed)
        cos = np.einsum("ij,ij->i", old_v, velocity) / np.maximum(old_speed * new_speed, 1e-12)
        turned = np.flatnonzero(moving & (cos < self.reverse_cos))
        if turned.size == 0:
            return
        tracks, old_v, old_speed = tracks[turned], old_v[turned], old_speed[turned]
        start = self.pos[tracks]
        elapsed = self.time_s - self.seen_s[tracks]
        # out at the old velocity for tau, back for the rest: along the line of motion the
        # body moved (2 tau - elapsed) * speed, so tau follows from where it is now
        along = np.einsum("ij,ij->i", position[turned] - start, old_v) / old_speed
        tau = np.clip((along / old_speed + elapsed) / 2.0, 0.0, elapsed)
        points = start + old_v * tau[:, None]
        for track, point in zip(tracks.tolist(), points, strict=True):  # a few turns a minute
            slots = self.turns[track]
            known = np.isfinite(slots[:, 0])
            near = known & (np.linalg.norm(slots - point, axis=1) < self.merge_cm)
            if near.any():
                slots[int(np.argmax(near))] = point
            elif not known.all():
                slots[int(np.argmin(known))] = point
            else:  # full: the oldest slot goes
                slots[:-1] = slots[1:]
                slots[-1] = point
            self.turns_seen += 1

    def _distances(self, tracks, position, velocity) -> np.ndarray:
        """Turn distances of the observed bodies. Every track's turn points count for a body
        of the same radius on whose line of motion they lie, so a body that was out of sight
        long enough to start a new track keeps what its old one learnt."""
        out = np.full((len(tracks), 2), np.inf)
        known = np.isfinite(self.turns[:, :, 0]).reshape(-1)
        if not known.any():
            return out
        points = self.turns.reshape(-1, 2)[known]  # (p, 2)
        owner_radius = np.repeat(self.radius, _SLOTS)[known]
        radius = self.radius[tracks]
        speed = np.linalg.norm(velocity, axis=1)
        unit = velocity / np.maximum(speed, 1e-12)[:, None]
        rel = points[None, :, :] - position[:, None, :]  # (m, p, 2)
        along = np.einsum("mpk,mk->mp", rel, unit)
        lateral = np.abs(rel[:, :, 0] * unit[:, None, 1] - rel[:, :, 1] * unit[:, None, 0])
        usable = (
            (np.abs(owner_radius[None, :] - radius[:, None]) <= 0.5)
            & (lateral < self.lateral_cm)
            & (speed[:, None] > self.min_speed)
        )
        ahead = np.where(usable & (along > 0.5), along, np.inf).min(axis=1)
        behind = np.where(usable & (along < -0.5), -along, np.inf).min(axis=1)
        out[:, 0] = ahead
        out[:, 1] = np.where(np.isfinite(ahead), behind, np.inf)
        return out
