//! Observation layouts (see [`ObservationMode`]): the paper's full layout and the fixed-size
//! k-nearest layout. Both write into a caller's slice of exactly the layout's length.

use super::spec::{ObservationMode, ScenarioSpec};
use super::world::SwarmState;
use crate::world::physics::sub;
use crate::world::Vec2;

/// Numbers per k-nearest slot: relative x, relative y, validity flag.
pub const SLOT: usize = 3;

/// Length of the world's part of the observation (before the task's extras).
pub fn base_dim(spec: &ScenarioSpec) -> usize {
    let n = spec.robots.count;
    let prey = spec.prey.count;
    match spec.observation {
        ObservationMode::Full => {
            4 + 2 * (spec.landmarks.count + spec.obstacles.count) + 2 * (n - 1 + prey) + 2 * prey
        }
        ObservationMode::KNearest {
            robots,
            landmarks,
            obstacles,
        } => 4 + SLOT * (landmarks + obstacles + robots) + 4 * prey,
    }
}

/// `[v_i, p_i, L − p_i…, O − p_i…, p_j − p_i (j ≠ i, world order)…, v_prey…]`: spread.rs's and
/// tag.rs's layout for any counts.
pub(super) fn full(state: &SwarmState, i: usize, out: &mut [f64]) {
    let p_i = state.positions()[i];
    out[0..2].copy_from_slice(&state.velocities()[i]);
    out[2..4].copy_from_slice(&p_i);
    let mut k = 4;
    for &l in state.landmarks().iter().chain(state.obstacles()) {
        out[k..k + 2].copy_from_slice(&sub(l, p_i));
        k += 2;
    }
    for (j, &p_j) in state.positions().iter().enumerate() {
        if j != i {
            out[k..k + 2].copy_from_slice(&sub(p_j, p_i));
            k += 2;
        }
    }
    for v in state.prey_velocities() {
        out[k..k + 2].copy_from_slice(v);
        k += 2;
    }
    debug_assert_eq!(k, out.len());
}

/// `[v_i, p_i]`, then `k[0]` nearest landmarks, `k[1]` nearest obstacles, `k[2]` nearest other
/// robots as `[dx, dy, 1]` slots (`[0, 0, 0]` when fewer exist), then `[p − p_i, v]` per prey.
pub(super) fn k_nearest(state: &SwarmState, i: usize, k: [usize; 3], out: &mut [f64]) {
    let p_i = state.positions()[i];
    out[0..2].copy_from_slice(&state.velocities()[i]);
    out[2..4].copy_from_slice(&p_i);
    let mut at = 4;
    at = nearest(state.landmarks(), p_i, None, k[0], out, at);
    at = nearest(state.obstacles(), p_i, None, k[1], out, at);
    at = nearest(state.robots(), p_i, Some(i), k[2], out, at);
    for (p, v) in state.prey().iter().zip(state.prey_velocities()) {
        out[at..at + 2].copy_from_slice(&sub(*p, p_i));
        out[at + 2..at + 4].copy_from_slice(v);
        at += 4;
    }
    debug_assert_eq!(at, out.len());
}

/// Writes `k` slots for the points nearest to `origin` (skipping index `skip`), nearest first,
/// equal distances in index order, starting at `out[at]`; returns the index after the last slot.
///
/// Selection by repeated minimum over `(d², index)` pairs larger than the previous pick: `O(k·n)`
/// and no scratch buffer, so observing needs neither allocation nor `&mut self`. Squared
/// distances order exactly like distances and skip a square root.
fn nearest(
    points: &[Vec2],
    origin: Vec2,
    skip: Option<usize>,
    k: usize,
    out: &mut [f64],
    mut at: usize,
) -> usize {
    let mut prev: Option<(f64, usize)> = None;
    for _ in 0..k {
        let mut best: Option<(f64, usize)> = None;
        for (j, &p) in points.iter().enumerate() {
            if Some(j) == skip {
                continue;
            }
            let d = sub(p, origin);
            let d2 = d[0] * d[0] + d[1] * d[1];
            let after_prev = match prev {
                None => true,
                Some((pd, pj)) => d2 > pd || (d2 == pd && j > pj),
            };
            let better = match best {
                None => true,
                Some((bd, _)) => d2 < bd,
            };
            if after_prev && better {
                best = Some((d2, j));
            }
        }
        match best {
            Some((_, j)) => {
                let rel = sub(points[j], origin);
                out[at..at + SLOT].copy_from_slice(&[rel[0], rel[1], 1.0]);
            }
            None => out[at..at + SLOT].fill(0.0),
        }
        if best.is_some() {
            prev = best;
        }
        at += SLOT;
    }
    at
}
