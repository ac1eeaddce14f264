//! Particle physics of the fork's `core.py` (SPEC.md §1): the soft contact force and the
//! semi-implicit Euler integrator. Pure functions on fixed-size values; scenarios own the entity
//! arrays and call these in the fork's order.

use super::Vec2;

/// Integration time step.
pub const DT: f64 = 0.1;
/// Fraction of velocity lost per step, applied before the force.
pub const DAMPING: f64 = 0.25;
/// Stiffness of the soft contact.
pub const CONTACT_FORCE: f64 = 100.0;
/// Softness of the contact: the width of the softplus ramp.
pub const CONTACT_MARGIN: f64 = 1e-3;
/// Mass of every entity (the fork's `density` is unused).
pub const MASS: f64 = 1.0;

/// `log(1 + e^x)` without overflow for large `x` or loss of precision for very negative `x`
/// (the same branches as numpy's `logaddexp(0, x)`, which the fork calls).
#[inline]
pub fn softplus(x: f64) -> f64 {
    if x > 0.0 {
        x + (-x).exp().ln_1p()
    } else {
        x.exp().ln_1p()
    }
}

/// `a − b`.
#[inline]
pub fn sub(a: Vec2, b: Vec2) -> Vec2 {
    [a[0] - b[0], a[1] - b[1]]
}

/// Euclidean norm, written as the fork writes it (`sqrt(sum(square(.)))`).
#[inline]
pub fn norm(a: Vec2) -> f64 {
    (a[0] * a[0] + a[1] * a[1]).sqrt()
}

/// Centre distance between two points.
#[inline]
pub fn dist(a: Vec2, b: Vec2) -> f64 {
    norm(sub(a, b))
}

/// Gap (centre distance minus radii) beyond which `exp(−gap/k)` underflows to exactly 0 in f64
/// (`exp(x) = 0` for `x < −745.2`), so the fork's own computation yields a zero force. Pairs
/// farther apart are skipped without changing a single bit of the result.
pub const ZERO_FORCE_GAP: f64 = 750.0 * CONTACT_MARGIN;

/// Below this argument `exp(x) < 2⁻⁵³`, where `ln_1p(exp(x))` rounds to `exp(x)` itself.
const SOFTPLUS_TINY: f64 = -37.0;

/// The contact force `F` between entities at `pa` and `pb` whose radii sum to `size_sum`:
/// entity a receives `+F`, entity b receives `−F`.
///
/// `F = contact_force · (δ/d) · k·softplus(−(d − d_min)/k)` with `δ = pa − pb`. It is positive for
/// any finite gap in exact arithmetic, but in f64 it underflows to zero beyond [`ZERO_FORCE_GAP`]
/// (as in the fork); such pairs return zero before any transcendental function is evaluated. At
/// zero distance the direction is undefined (the fork yields NaN, an event of probability zero)
/// and the force is taken to be zero so the state stays finite.
#[inline]
pub fn contact_force(pa: Vec2, pb: Vec2, size_sum: f64) -> Vec2 {
    let delta = sub(pa, pb);
    let d2 = delta[0] * delta[0] + delta[1] * delta[1];
    let far = size_sum + ZERO_FORCE_GAP;
    if d2 > far * far || d2 == 0.0 {
        return [0.0, 0.0];
    }
    let d = d2.sqrt();
    let x = -(d - size_sum) / CONTACT_MARGIN;
    let softplus_x = if x < SOFTPLUS_TINY {
        x.exp()
    } else {
        softplus(x)
    };
    let penetration = softplus_x * CONTACT_MARGIN;
    // Same operation order as the fork: contact_force * delta / dist * penetration.
    [
        CONTACT_FORCE * delta[0] / d * penetration,
        CONTACT_FORCE * delta[1] / d * penetration,
    ]
}

/// One semi-implicit Euler step of a movable entity under the total force `f`:
/// damping, then the force, then the optional speed clamp, then the position update.
#[inline]
pub fn integrate(p: &mut Vec2, v: &mut Vec2, f: Vec2, max_speed: Option<f64>) {
    for d in 0..2 {
        v[d] *= 1.0 - DAMPING;
        v[d] += f[d] / MASS * DT;
    }
    if let Some(max) = max_speed {
        let speed = norm(*v);
        if speed > max {
            v[0] = v[0] / speed * max;
            v[1] = v[1] / speed * max;
        }
    }
    for d in 0..2 {
        p[d] += v[d] * DT;
    }
}

/// A uniform draw in `[low, high)` from the top 53 bits of one `u64` (numpy's `uniform` formula
/// `low + (high − low)·U`; bit parity with numpy is not a goal).
#[inline]
pub fn uniform<R: rand_core::RngCore + ?Sized>(rng: &mut R, low: f64, high: f64) -> f64 {
    let u = (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64);
    low + (high - low) * u
}

/// A point drawn uniformly in `[low, high)²`, x before y.
#[inline]
pub fn uniform_point<R: rand_core::RngCore + ?Sized>(rng: &mut R, low: f64, high: f64) -> Vec2 {
    let x = uniform(rng, low, high);
    let y = uniform(rng, low, high);
    [x, y]
}
