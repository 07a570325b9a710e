//! A deterministic, Markovian contact-point pushing planner for Push-T.
//!
//! Every step the planner looks at the current pusher position and T pose only:
//! 1. **Error.** The desired motion of the T is the error twist from its centre of area to the
//!    goal's, `E = (Δx, Δy, L·Δθ)` in the T frame (`L` = [`PushPlannerConfig::yaw_weight`]).
//! 2. **Contact choice.** Candidate contacts sit along the T's edges (every 1 cm, away from
//!    corners), each pushed along its inward normal. A quasi-static point-push model with an
//!    ellipsoidal limit surface (characteristic length of the T's area distribution) predicts
//!    the twist of each push; its score is the cosine to `E`, minus a cost for the free-space
//!    path the pusher needs to get there.
//! 3. **Hysteresis without memory.** If the pusher already touches an edge (a function of the
//!    current observation) and pushing there still scores well enough, it keeps pushing there;
//!    only a much better contact makes it leave.
//! 4. **Approach.** Otherwise it moves toward the chosen contact's pre-contact point along the
//!    shortest collision-free path of a visibility graph around the T grown by the pusher
//!    radius plus a margin.
//! 5. **Return (variant D).** Once the T is within a band tighter than the success tolerance
//!    (or within the tolerance with the pusher already clear of it), the pusher returns to its
//!    start along the same kind of path.
//!
//! The action is thus a function of the newest observation alone (trivially 2-Markovian); the
//! previous observation is not needed.
//!
//! [`MarkovianPushExpert::plan`] exposes the step's [`Decision`] (approach candidate `i`, push
//! on edge `e`, return, hold) with its target, and [`MarkovianPushExpert::target_for`] the
//! target of any decision, so that [`non_markovian::NonMarkovianPushExpert`] can delay phase
//! changes, and [`MarkovianPushExpert::with_offsets`] builds a planner with per-episode
//! target offsets (its latent plan).

pub mod non_markovian;

pub use non_markovian::{NonMarkovianConfig, NonMarkovianPushExpert};

use crate::expert::Expert;
use olx_core::env::Observation;
use olx_tasks::pusht::geometry::{
    tee_contains_local, tee_distance_local, Pose2, Rect, PUSHER_RADIUS, TEE_OUTLINE, TEE_RECTS,
};
use olx_tasks::pusht::{PushTConfig, Variant};
use serde::{Deserialize, Serialize};

/// Tuning of the pushing planner. Lengths in m, angles in rad.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PushPlannerConfig {
    /// Meters of error per radian of yaw error in the error twist.
    pub yaw_weight: f64,
    /// Clearance kept between the pusher's surface and the T while moving around it.
    pub clearance: f64,
    /// Largest pusher displacement per step while moving in free space.
    pub max_travel: f64,
    /// Largest push into the T per step.
    pub max_push: f64,
    /// Smallest push into the T per step.
    pub min_push: f64,
    /// Score cost per meter of approach path.
    pub path_cost: f64,
    /// Keep pushing at the current contact while its score is at least this…
    pub keep_min_score: f64,
    /// …and at most this much below the best candidate's.
    pub keep_margin: f64,
    /// Variant D: start returning once the T is within this distance of the goal…
    pub return_position: f64,
    /// …and this yaw error.
    pub return_yaw: f64,
}

impl Default for PushPlannerConfig {
    fn default() -> Self {
        Self {
            yaw_weight: 0.15,
            clearance: 0.008,
            max_travel: 0.05,
            max_push: 0.02,
            min_push: 0.002,
            path_cost: 0.5,
            keep_min_score: 0.3,
            keep_margin: 0.35,
            return_position: 0.008,
            return_yaw: 2.0_f64.to_radians(),
        }
    }
}

/// One candidate contact in the T frame.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    /// Index of the edge in [`TEE_OUTLINE`] (edge `i` runs from vertex `i` to `i + 1`).
    edge: usize,
    /// Contact point on the T's edge.
    point: [f64; 2],
    /// Push direction (inward edge normal).
    dir: [f64; 2],
    /// Pusher centre before the push.
    pre: [f64; 2],
}

fn add(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] + b[0], a[1] + b[1]]
}
fn sub(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}
fn scale(a: [f64; 2], s: f64) -> [f64; 2] {
    [a[0] * s, a[1] * s]
}
fn dot(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}
fn cross(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}
fn norm(a: [f64; 2]) -> f64 {
    a[0].hypot(a[1])
}

/// What the planner decided to do at one step (see [`MarkovianPushExpert::plan`]). Points
/// and directions are in the T frame (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Decision {
    /// Move around the T toward the pre-contact point of candidate contact `candidate`.
    Approach {
        /// Index of the candidate contact (see [`MarkovianPushExpert::n_candidates`]).
        candidate: usize,
    },
    /// Push the T at `point` of edge `edge` along `dir` (the inward edge normal).
    Push {
        /// Index of the edge in the T outline ([`TEE_OUTLINE`]).
        edge: usize,
        /// Contact point on the edge (T frame, m).
        point: [f64; 2],
        /// Push direction (T frame, unit).
        dir: [f64; 2],
    },
    /// Variant D: the T is placed; move the pusher back to its start.
    Return,
    /// Nothing to do (no candidate contact): keep the pusher where it is.
    Hold,
}

impl Decision {
    /// Whether two decisions are the same phase of the plan: an approach to the same
    /// candidate, a push on the same edge (wherever along it), or both return or hold. A
    /// change of phase is what the non-Markovian expert's sticky transitions delay.
    pub fn same_phase(&self, other: &Decision) -> bool {
        match (self, other) {
            (Decision::Approach { candidate: a }, Decision::Approach { candidate: b }) => a == b,
            (Decision::Push { edge: a, .. }, Decision::Push { edge: b, .. }) => a == b,
            (Decision::Return, Decision::Return) | (Decision::Hold, Decision::Hold) => true,
            _ => false,
        }
    }

    /// A short name of the decision's phase: `"approach <candidate>"`, `"push edge <edge>"`,
    /// `"return"` or `"hold"`.
    pub fn label(&self) -> String {
        match self {
            Decision::Approach { candidate } => format!("approach {candidate}"),
            Decision::Push { edge, .. } => format!("push edge {edge}"),
            Decision::Return => "return".to_string(),
            Decision::Hold => "hold".to_string(),
        }
    }
}

/// A decision and where it puts the pusher next (world frame, m; before the per-step travel
/// limit is applied).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plan {
    /// The decision.
    pub decision: Decision,
    /// The pusher target it leads to.
    pub target: [f64; 2],
}

/// The Markovian Push-T expert (see the module docs). Output: variant M, a delta `[dx, dy]`
/// (m, ≤ `max_travel` per axis); variant D, an absolute target `[x, y]` (m) at most
/// `max_travel` from the measured pusher position.
#[derive(Debug, Clone)]
pub struct MarkovianPushExpert {
    task: PushTConfig,
    cfg: PushPlannerConfig,
    com: [f64; 2],
    c_ls: f64,
    candidates: Vec<Candidate>,
    waypoints: Vec<[f64; 2]>,
    /// Where variant D returns the pusher to (world frame; the pusher's start).
    return_point: [f64; 2],
}

impl MarkovianPushExpert {
    /// An expert for the Push-T variant `task` with the default planner tuning.
    pub fn new(task: PushTConfig) -> Self {
        Self::with_config(task, PushPlannerConfig::default())
    }

    /// An expert with an explicit planner tuning.
    pub fn with_config(task: PushTConfig, cfg: PushPlannerConfig) -> Self {
        // Centre of area and mean distance of the area from it (the limit-surface length).
        let n = 200;
        let (mut a, mut cx, mut cy) = (0.0, 0.0, 0.0);
        let mut pts = Vec::new();
        for iy in 0..n {
            for ix in 0..n {
                let p = [
                    -0.1 + 0.2 * (ix as f64 + 0.5) / n as f64,
                    -0.0625 + 0.2 * (iy as f64 + 0.5) / n as f64,
                ];
                if tee_contains_local(p) {
                    a += 1.0;
                    cx += p[0];
                    cy += p[1];
                    pts.push(p);
                }
            }
        }
        let com = [cx / a, cy / a];
        let c_ls = pts.iter().map(|p| norm(sub(*p, com))).sum::<f64>() / a;
        let standoff = PUSHER_RADIUS + cfg.clearance + 0.006;
        let mut candidates = Vec::new();
        for i in 0..TEE_OUTLINE.len() {
            let (p0, p1) = (TEE_OUTLINE[i], TEE_OUTLINE[(i + 1) % TEE_OUTLINE.len()]);
            let e = sub(p1, p0);
            let len = norm(e);
            let t = scale(e, 1.0 / len);
            let out = [t[1], -t[0]];
            let k = ((len - 0.016) / 0.01).floor().max(0.0) as usize + 1;
            for j in 0..k {
                let s = if k == 1 {
                    len / 2.0
                } else {
                    0.008 + (len - 0.016) * j as f64 / (k - 1) as f64
                };
                let point = add(p0, scale(t, s));
                let pre = add(point, scale(out, standoff));
                if tee_distance_local(pre) >= standoff - 1e-9 {
                    candidates.push(Candidate {
                        edge: i,
                        point,
                        dir: scale(out, -1.0),
                        pre,
                    });
                }
            }
        }
        let w = PUSHER_RADIUS + cfg.clearance + 0.006;
        let mut waypoints = Vec::new();
        for r in TEE_RECTS {
            for (sx, sy) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                let p = [
                    r.center[0] + sx * (r.half[0] + w),
                    r.center[1] + sy * (r.half[1] + w),
                ];
                if tee_distance_local(p) >= w - 1e-9 {
                    waypoints.push(p);
                }
            }
        }
        Self {
            return_point: task.pusher_start,
            task,
            cfg,
            com,
            c_ls,
            candidates,
            waypoints,
        }
    }

    /// A copy whose targets carry per-episode offsets (the non-Markovian latent plan):
    /// candidate `i`'s contact and pre-contact points slide by `contact_shift[i]` along their
    /// edge (m; kept 6 mm from the edge's ends, and unshifted where the shifted pre-contact
    /// point would come too close to the T), approach waypoint `j` moves outward, away from
    /// the T, by `|waypoint_shift[j]|` (m), and variant D's return point moves by
    /// `return_shift` (world frame, m). Missing entries mean no offset.
    pub fn with_offsets(
        &self,
        contact_shift: &[f64],
        waypoint_shift: &[f64],
        return_shift: [f64; 2],
    ) -> Self {
        let mut out = self.clone();
        let standoff = PUSHER_RADIUS + self.cfg.clearance + 0.006;
        for (cand, &s) in out.candidates.iter_mut().zip(contact_shift) {
            let (p0, p1) = (
                TEE_OUTLINE[cand.edge],
                TEE_OUTLINE[(cand.edge + 1) % TEE_OUTLINE.len()],
            );
            let e = sub(p1, p0);
            let len = norm(e);
            let t = scale(e, 1.0 / len);
            let along = dot(sub(cand.point, p0), t);
            let shifted = (along + s).clamp(0.006, (len - 0.006).max(0.006)) - along;
            let pre = add(cand.pre, scale(t, shifted));
            if tee_distance_local(pre) >= standoff - 1e-9 {
                cand.point = add(cand.point, scale(t, shifted));
                cand.pre = pre;
            }
        }
        for (w, &s) in out.waypoints.iter_mut().zip(waypoint_shift) {
            if let Some(n) = self.touching_any(*w) {
                *w = add(*w, scale(n, s.abs()));
            }
        }
        out.return_point = add(self.return_point, return_shift);
        out
    }

    /// The planner tuning.
    pub fn config(&self) -> &PushPlannerConfig {
        &self.cfg
    }

    /// Number of approach waypoints around the T (see [`Self::with_offsets`]).
    pub fn n_waypoints(&self) -> usize {
        self.waypoints.len()
    }

    /// The Push-T config this expert plans for.
    pub fn task(&self) -> &PushTConfig {
        &self.task
    }

    fn inflate(&self) -> f64 {
        PUSHER_RADIUS + self.cfg.clearance
    }

    fn segment_clear(&self, a: [f64; 2], b: [f64; 2]) -> bool {
        let m = self.inflate();
        !TEE_RECTS
            .iter()
            .any(|r: &Rect| r.intersects_segment(a, b, m))
    }

    /// Next point toward `goal` (T frame) on the shortest collision-free path from `p`, and
    /// the path's length.
    fn path_step(&self, p: [f64; 2], goal: [f64; 2]) -> ([f64; 2], f64) {
        if self.segment_clear(p, goal) {
            return (goal, norm(sub(goal, p)));
        }
        // Dijkstra over [p, goal, waypoints...].
        let mut nodes = vec![p, goal];
        nodes.extend_from_slice(&self.waypoints);
        let n = nodes.len();
        let mut dist = vec![f64::INFINITY; n];
        let mut prev = vec![usize::MAX; n];
        let mut done = vec![false; n];
        dist[0] = 0.0;
        for _ in 0..n {
            let mut u = usize::MAX;
            for i in 0..n {
                if !done[i] && dist[i].is_finite() && (u == usize::MAX || dist[i] < dist[u]) {
                    u = i;
                }
            }
            if u == usize::MAX || u == 1 {
                break;
            }
            done[u] = true;
            for v in 0..n {
                if done[v] || v == u {
                    continue;
                }
                let d = dist[u] + norm(sub(nodes[v], nodes[u]));
                if d < dist[v] && self.segment_clear(nodes[u], nodes[v]) {
                    dist[v] = d;
                    prev[v] = u;
                }
            }
        }
        if !dist[1].is_finite() {
            // No path (should not happen outside the grown T): head straight for the goal.
            return (goal, norm(sub(goal, p)) + 1.0);
        }
        let mut v = 1;
        while prev[v] != 0 {
            v = prev[v];
        }
        (nodes[v], dist[1])
    }

    /// Predicted twist `(vx, vy, L·ω)` of the T per meter of pusher travel at `point`
    /// pushing along `dir` (T frame).
    fn twist(&self, point: [f64; 2], dir: [f64; 2]) -> [f64; 3] {
        let r = sub(point, self.com);
        let m = cross(r, dir);
        let c2 = self.c_ls * self.c_ls;
        let w = m / c2;
        let k = 1.0 / (1.0 + m * m / c2);
        [dir[0] * k, dir[1] * k, self.cfg.yaw_weight * w * k]
    }

    /// Score (cosine to the error) and push length that best reduces the error.
    fn evaluate(&self, e: [f64; 3], point: [f64; 2], dir: [f64; 2]) -> (f64, f64) {
        let t = self.twist(point, dir);
        let tt = t[0] * t[0] + t[1] * t[1] + t[2] * t[2];
        let et = e[0] * t[0] + e[1] * t[1] + e[2] * t[2];
        let ee = (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
        (et / (tt.sqrt() * ee.max(1e-12)), et / tt)
    }

    /// Closest point of the T outline to `p`, with the inward normal of its edge and the
    /// edge's index, when that point lies inside an edge (not at a corner).
    fn touching(&self, p: [f64; 2]) -> Option<([f64; 2], [f64; 2], usize)> {
        // (closest point, inward normal, distance, inside the edge, edge index)
        type Closest = ([f64; 2], [f64; 2], f64, bool, usize);
        let mut best: Option<Closest> = None;
        for i in 0..TEE_OUTLINE.len() {
            let (a, b) = (TEE_OUTLINE[i], TEE_OUTLINE[(i + 1) % TEE_OUTLINE.len()]);
            let e = sub(b, a);
            let len = norm(e);
            let s = (dot(sub(p, a), e) / (len * len)).clamp(0.0, 1.0);
            let q = add(a, scale(e, s));
            let d = norm(sub(p, q));
            let interior = s * len > 0.004 && (1.0 - s) * len > 0.004;
            if best.is_none_or(|b| d < b.2) {
                let t = scale(e, 1.0 / len);
                best = Some((q, [-t[1], t[0]], d, interior, i));
            }
        }
        let (q, inward, d, interior, edge) = best?;
        (interior && d < PUSHER_RADIUS + 0.006).then_some((q, inward, edge))
    }

    /// The error twist `(Δx, Δy, L·Δθ)` (T frame) that the planner wants the T to move by.
    fn error(&self, tee: Pose2) -> [f64; 3] {
        let goal = self.task.goal;
        let exy = tee.dir_to_local(sub(goal.to_world(self.com), tee.to_world(self.com)));
        let dyaw = olx_tasks::pusht::geometry::wrap_angle(goal.yaw - tee.yaw);
        [exy[0], exy[1], self.cfg.yaw_weight * dyaw]
    }

    /// Pusher target (world) of a push at `point` along `dir` (T frame): the pusher centre at
    /// contact moved by the push length that best reduces the error `e`, clamped to
    /// `[min_push, max_push]`.
    fn push_target(
        &self,
        e: [f64; 3],
        point: [f64; 2],
        dir: [f64; 2],
        min_push: f64,
        tee: Pose2,
    ) -> [f64; 2] {
        let (_, push) = self.evaluate(e, point, dir);
        let d = push.clamp(min_push, self.cfg.max_push);
        let contact_centre = sub(point, scale(dir, PUSHER_RADIUS));
        tee.to_world(add(contact_centre, scale(dir, d)))
    }

    /// The planner's decision for a pusher at `pusher` and a T at `tee` (world frame, m and
    /// rad), with where it puts the pusher next (see the module docs). A function of these
    /// two values alone.
    pub fn plan(&self, pusher: [f64; 2], tee: Pose2) -> Plan {
        let c = &self.cfg;
        let p = tee.to_local(pusher);
        let goal = self.task.goal;
        if self.task.variant == Variant::D {
            let dyaw = olx_tasks::pusht::geometry::wrap_angle(goal.yaw - tee.yaw);
            let placed_tight =
                tee.distance(&goal) <= c.return_position && dyaw.abs() <= c.return_yaw;
            let placed = tee.distance(&goal) <= self.task.position_tolerance * 0.95
                && dyaw.abs() <= self.task.yaw_tolerance * 0.95;
            let clear = tee_distance_local(p) > PUSHER_RADIUS + c.clearance;
            if placed_tight || (placed && clear) {
                return Plan {
                    decision: Decision::Return,
                    target: self.travel(p, tee.to_local(self.return_point), tee),
                };
            }
        }
        let e = self.error(tee);
        // Best candidate overall, including the approach cost.
        let mut best: Option<(usize, f64, f64)> = None;
        for (i, cand) in self.candidates.iter().enumerate() {
            let (score, _) = self.evaluate(e, cand.point, cand.dir);
            let (_, len) = self.path_step(p, cand.pre);
            let total = score - c.path_cost * len;
            if best.is_none_or(|b| total > b.2) {
                best = Some((i, score, total));
            }
        }
        let Some((index, best_score, _)) = best else {
            return Plan {
                decision: Decision::Hold,
                target: pusher,
            };
        };
        let cand = self.candidates[index];
        // Keep pushing where the pusher is while that is still good enough.
        if let Some((q, dir, edge)) = self.touching(p) {
            let (score, _) = self.evaluate(e, q, dir);
            if score >= c.keep_min_score.max(best_score - c.keep_margin) {
                return Plan {
                    decision: Decision::Push {
                        edge,
                        point: q,
                        dir,
                    },
                    target: self.push_target(e, q, dir, c.min_push, tee),
                };
            }
        }
        // In the corridor in front of the chosen contact: push.
        let rel = sub(p, cand.point);
        let along = dot(rel, cand.dir);
        let lateral = cross(cand.dir, rel).abs();
        let standoff = norm(sub(cand.pre, cand.point));
        if lateral < 0.004 && along <= 0.0 && along >= -(standoff + 0.008) {
            return Plan {
                decision: Decision::Push {
                    edge: cand.edge,
                    point: cand.point,
                    dir: cand.dir,
                },
                target: self.push_target(e, cand.point, cand.dir, c.min_push, tee),
            };
        }
        Plan {
            decision: Decision::Approach { candidate: index },
            target: self.travel(p, cand.pre, tee),
        }
    }

    /// Where `decision` puts the pusher next (world frame) for the pusher at `pusher` and the
    /// T at `tee`, even when [`Self::plan`] would now decide otherwise. Pushes use
    /// `min_push` as the smallest push (m; the planner's own is
    /// [`PushPlannerConfig::min_push`]). An approach to a candidate index that does not exist
    /// holds the pusher where it is.
    pub fn target_for(
        &self,
        decision: &Decision,
        pusher: [f64; 2],
        tee: Pose2,
        min_push: f64,
    ) -> [f64; 2] {
        let p = tee.to_local(pusher);
        match *decision {
            Decision::Hold => pusher,
            Decision::Return => self.travel(p, tee.to_local(self.return_point), tee),
            Decision::Approach { candidate } => match self.candidates.get(candidate) {
                Some(cand) => self.travel(p, cand.pre, tee),
                None => pusher,
            },
            Decision::Push { point, dir, .. } => {
                self.push_target(self.error(tee), point, dir, min_push, tee)
            }
        }
    }

    /// Number of candidate contacts (indices of [`Decision::Approach`]).
    pub fn n_candidates(&self) -> usize {
        self.candidates.len()
    }

    /// Pre-contact point and outward edge normal (T frame) of candidate `index`, if it exists.
    pub fn pre_contact(&self, index: usize) -> Option<([f64; 2], [f64; 2])> {
        self.candidates
            .get(index)
            .map(|c| (c.pre, scale(c.dir, -1.0)))
    }

    /// Edge (index into [`TEE_OUTLINE`]) of candidate `index`, if it exists.
    pub fn candidate_edge(&self, index: usize) -> Option<usize> {
        self.candidates.get(index).map(|c| c.edge)
    }

    /// Moves toward `goal` (T frame) around the T, leaving the grown T first if inside it.
    fn travel(&self, p: [f64; 2], goal: [f64; 2], tee: Pose2) -> [f64; 2] {
        let d = tee_distance_local(p);
        let grown = self.inflate();
        if d < grown - 1e-6 {
            // Step straight out of the grown T, away from the nearest point of the T.
            let away = match self.touching_any(p) {
                Some(n) => n,
                None => {
                    let v = sub(p, self.com);
                    scale(v, 1.0 / norm(v).max(1e-9))
                }
            };
            return tee.to_world(add(p, scale(away, grown + 0.004 - d)));
        }
        let (next, _) = self.path_step(p, goal);
        tee.to_world(next)
    }

    /// Outward unit direction from the nearest point of the T to `p`.
    fn touching_any(&self, p: [f64; 2]) -> Option<[f64; 2]> {
        let mut best: Option<([f64; 2], f64)> = None;
        for i in 0..TEE_OUTLINE.len() {
            let (a, b) = (TEE_OUTLINE[i], TEE_OUTLINE[(i + 1) % TEE_OUTLINE.len()]);
            let e = sub(b, a);
            let s = (dot(sub(p, a), e) / dot(e, e)).clamp(0.0, 1.0);
            let q = add(a, scale(e, s));
            let d = norm(sub(p, q));
            if best.is_none_or(|b| d < b.1) {
                best = Some((q, d));
            }
        }
        let (q, d) = best?;
        if d < 1e-9 || tee_contains_local(p) {
            return None;
        }
        Some(scale(sub(p, q), 1.0 / d))
    }

    /// Reads the pusher position and the T pose (world frame) from an observation (pusher in
    /// `proprio[0..2]`, T pose in `privileged[0..3]`); `None` when it is too short.
    pub fn read(obs: &Observation) -> Option<([f64; 2], Pose2)> {
        if obs.proprio.len() < 2 || obs.privileged.len() < 3 {
            return None;
        }
        Some((
            [obs.proprio[0], obs.proprio[1]],
            Pose2::new(obs.privileged[0], obs.privileged[1], obs.privileged[2]),
        ))
    }

    /// The action used when an observation cannot be read: a zero delta (M) or the pusher's
    /// start (D).
    pub fn fallback_action(&self) -> Vec<f64> {
        match self.task.variant {
            Variant::M => vec![0.0, 0.0],
            Variant::D => self.task.pusher_start.to_vec(),
        }
    }

    /// The action that moves the pusher from `pusher` toward `target` (world frame, m): the
    /// displacement, scaled down to at most `min(max_travel, max_delta)` per axis, as a delta
    /// (M) or as the absolute target it reaches (D).
    pub fn action_toward(&self, pusher: [f64; 2], target: [f64; 2]) -> Vec<f64> {
        let mut delta = sub(target, pusher);
        let m = delta[0].abs().max(delta[1].abs());
        let lim = self.cfg.max_travel.min(self.task.max_delta);
        if m > lim {
            delta = scale(delta, lim / m);
            // The scaling can overshoot the limit by an ulp.
            delta = [delta[0].clamp(-lim, lim), delta[1].clamp(-lim, lim)];
        }
        match self.task.variant {
            Variant::M => delta.to_vec(),
            Variant::D => add(pusher, delta).to_vec(),
        }
    }

    /// The action for one observation (pusher in `proprio[0..2]`, T pose in `privileged`).
    /// Returns [`Self::fallback_action`] for an observation too short to read.
    pub fn action(&self, obs: &Observation) -> Vec<f64> {
        match Self::read(obs) {
            Some((pusher, tee)) => self.action_toward(pusher, self.plan(pusher, tee).target),
            None => self.fallback_action(),
        }
    }
}

impl Expert for MarkovianPushExpert {
    fn act(&mut self, obs_history: &[Observation]) -> Vec<f64> {
        match obs_history.last() {
            Some(obs) => self.action(obs),
            // Nothing to read: the same fallback as for a truncated observation.
            None => self.fallback_action(),
        }
    }

    /// Nothing to forget and no latent variables: the seed is unused.
    fn reset(&mut self, _seed: u64) {}

    /// The planner's decision ([`Decision::label`]).
    fn state_label(&self, obs_history: &[Observation]) -> Option<String> {
        let (pusher, tee) = Self::read(obs_history.last()?)?;
        Some(self.plan(pusher, tee).decision.label())
    }
}
