//! The scripted prey of `simple_tag_coop` (SPEC.md §3). Its output is used directly as its force.

use super::physics::{dist, uniform};
use super::Vec2;

/// Candidate escape vectors sampled per step by the prey heuristic.
pub const N_CANDIDATES: usize = 100;
/// Waypoints checked along a candidate in the intended (v2) heuristic.
pub const N_WAYPOINTS: usize = 5;
/// Score that marks a blocked candidate in the v2 heuristic.
const BLOCKED_SCORE: f64 = -1e7;

/// A point uniform in the unit disk: radius `√U₁`, angle `2π·U₂`.
#[inline]
pub fn unit_disk_point<R: rand_core::RngCore + ?Sized>(rng: &mut R) -> Vec2 {
    let length = uniform(rng, 0.0, 1.0).sqrt();
    let angle = core::f64::consts::PI * uniform(rng, 0.0, 2.0);
    [length * angle.cos(), length * angle.sin()]
}

/// The prey's policy as it actually ran: the fork's scoring bugs make every candidate score the
/// same, so `argmax` picks candidate 0 — a force drawn uniformly in the unit disk every step,
/// independent of the predators.
///
/// Only that one candidate is drawn (not the fork's 200 uniforms) since the rest never matter and
/// RNG parity with numpy is not a goal. The fork's "blocked → zero force" branch needs a root-sum
/// of 100 squared distances below ~0.13, which cannot happen (it is ≳1.4), so it is left out.
#[inline]
pub fn random_force<R: rand_core::RngCore + ?Sized>(rng: &mut R) -> Vec2 {
    unit_disk_point(rng)
}

/// The intended fleeing heuristic (the fork's `simple_tag_coop_v2.py`): sample 100 candidate
/// vectors in the unit disk; reject a candidate if any of its waypoints at fractions `(i+1)/5`
/// comes within the size sum of another agent; score the rest by the summed distance of the
/// candidate's end point from the other agents; the force is the best candidate, or zero when even
/// the best is blocked. Landmarks are ignored, as in the fork.
///
/// `prey` is the prey's position, `others` the other agents' positions and radii, `prey_size` the
/// prey's radius.
pub fn flee_force<R: rand_core::RngCore + ?Sized>(
    rng: &mut R,
    prey: Vec2,
    prey_size: f64,
    others: &[(Vec2, f64)],
) -> Vec2 {
    // Lengths first, then angles, as the fork draws them.
    let mut length = [0.0; N_CANDIDATES];
    for l in length.iter_mut() {
        *l = uniform(rng, 0.0, 1.0).sqrt();
    }
    let mut best = [0.0, 0.0];
    let mut best_score = f64::NEG_INFINITY;
    for &len in length.iter() {
        let angle = core::f64::consts::PI * uniform(rng, 0.0, 2.0);
        let candidate = [len * angle.cos(), len * angle.sin()];
        let score = flee_score(prey, prey_size, candidate, others);
        // Strictly greater: ties keep the earliest candidate, like numpy's argmax.
        if score > best_score {
            best_score = score;
            best = candidate;
        }
    }
    if best_score < 0.0 {
        [0.0, 0.0]
    } else {
        best
    }
}

/// Score of one candidate escape vector in the v2 heuristic.
fn flee_score(prey: Vec2, prey_size: f64, candidate: Vec2, others: &[(Vec2, f64)]) -> f64 {
    for w in 0..N_WAYPOINTS {
        let frac = (w + 1) as f64 / N_WAYPOINTS as f64;
        let waypoint = [prey[0] + frac * candidate[0], prey[1] + frac * candidate[1]];
        if others
            .iter()
            .any(|&(p, size)| dist(waypoint, p) < size + prey_size)
        {
            return BLOCKED_SCORE;
        }
    }
    let end = [prey[0] + candidate[0], prey[1] + candidate[1]];
    others.iter().map(|&(p, _)| dist(end, p)).sum()
}
