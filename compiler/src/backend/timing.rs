//! Time parameterisation of a piecewise-linear joint path (TOPP-like: a forward and a backward
//! pass over the knots under velocity and acceleration bounds, trapezoidal within each segment).
//!
//! The path goes straight in joint space from knot to knot. Along segment `i` the path parameter
//! `s` grows by `L_i` (the largest joint change, radians, for joint-space motions; the largest
//! gripper displacement, metres, for Cartesian lines). Joint `j` moves `D_ij = q_{i+1,j} - q_ij`, so
//! `|qdot_j| = |D_ij| / L_i * sdot` and likewise for accelerations: each joint's velocity limit
//! (scaled) and the acceleration limit bound `sdot` and `sddot` on the segment; a Cartesian speed
//! bounds `sdot` through the gripper's displacement. Knots of joint-space motions are stops (the
//! direction changes there); the knots of a densely sampled straight line are passed through.

/// The limits of one trajectory.
pub(crate) struct Limits<'a> {
    /// Per degree of freedom (the moving arms' joints concatenated), rad/s.
    pub velocity: &'a [f64],
    /// Joint acceleration limit, rad/s^2.
    pub acceleration: f64,
    /// Largest gripper speed, m/s, if any.
    pub cartesian_speed: Option<f64>,
    /// Stop at every knot (joint-space motions through waypoints).
    pub stop_at_knots: bool,
}

/// Times of the knots, from 0. `knots[k]` is the concatenated joint vector at knot `k` and
/// `chords[i]` the largest gripper displacement (metres) over segment `i`.
pub(crate) fn parameterise(knots: &[Vec<f64>], chords: &[f64], limits: &Limits) -> Vec<f64> {
    let n = knots.len();
    if n < 2 {
        return vec![0.0; n];
    }
    let cartesian = limits.cartesian_speed.is_some() && !limits.stop_at_knots;
    // Per segment: length in s, max sdot, max sddot.
    let mut seg = Vec::with_capacity(n - 1);
    for i in 0..n - 1 {
        let d: Vec<f64> = knots[i + 1].iter().zip(&knots[i]).map(|(b, a)| b - a).collect();
        let dmax = d.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let len = if cartesian { chords[i] } else { dmax };
        if len <= 1e-12 || dmax <= 1e-12 && chords[i] <= 1e-12 {
            seg.push((0.0, f64::INFINITY, f64::INFINITY));
            continue;
        }
        let mut vmax = f64::INFINITY;
        let mut amax = f64::INFINITY;
        for (j, dj) in d.iter().enumerate() {
            if dj.abs() > 1e-12 {
                vmax = vmax.min(limits.velocity[j] * len / dj.abs());
                amax = amax.min(limits.acceleration * len / dj.abs());
            }
        }
        if let Some(v) = limits.cartesian_speed
            && chords[i] > 1e-12
        {
            vmax = vmax.min(v * len / chords[i]);
        }
        seg.push((len, vmax, amax));
    }
    // Velocity bound at each knot.
    let mut v = vec![0.0f64; n];
    for k in 1..n - 1 {
        v[k] = if limits.stop_at_knots { 0.0 } else { seg[k - 1].1.min(seg[k].1) };
    }
    for i in 0..n - 1 {
        let (len, _, a) = seg[i];
        if len > 0.0 {
            v[i + 1] = v[i + 1].min((v[i] * v[i] + 2.0 * a * len).sqrt());
        }
    }
    for i in (0..n - 1).rev() {
        let (len, _, a) = seg[i];
        if len > 0.0 {
            v[i] = v[i].min((v[i + 1] * v[i + 1] + 2.0 * a * len).sqrt());
        }
    }
    let mut t = vec![0.0; n];
    for i in 0..n - 1 {
        let (len, vm, a) = seg[i];
        t[i + 1] = t[i] + if len > 0.0 { segment_time(len, v[i], v[i + 1], vm, a) } else { 0.0 };
    }
    t
}

/// Time to cover `len` starting at `v0`, ending at `v1`, under `vm` and `a` (trapezoid or triangle).
fn segment_time(len: f64, v0: f64, v1: f64, vm: f64, a: f64) -> f64 {
    let (v0, v1) = (v0.min(vm), v1.min(vm));
    let accel_len = (vm * vm - v0 * v0) / (2.0 * a) + (vm * vm - v1 * v1) / (2.0 * a);
    if accel_len <= len {
        (vm - v0) / a + (vm - v1) / a + (len - accel_len) / vm
    } else {
        let vp = ((2.0 * a * len + v0 * v0 + v1 * v1) / 2.0).sqrt();
        ((vp - v0) / a + (vp - v1) / a).max(0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_single_joint_follows_a_trapezoid() {
        // 1 rad at 0.5 rad/s and 1 rad/s^2: 0.5 s up and 0.5 s down (0.125 rad each), 0.75 rad cruising 1.5 s.
        let knots = vec![vec![0.0, 0.0], vec![1.0, 0.2]];
        let lim = Limits { velocity: &[0.5, 0.5], acceleration: 1.0, cartesian_speed: None, stop_at_knots: true };
        let t = parameterise(&knots, &[0.3], &lim);
        assert!((t[1] - 2.5).abs() < 1e-9, "{t:?}");
        // Short move: a triangle, 2 * sqrt(0.1 / 1).
        let t = parameterise(&[vec![0.0], vec![0.1]], &[0.05], &Limits { velocity: &[0.5], ..lim });
        assert!((t[1] - 2.0 * 0.1f64.sqrt()).abs() < 1e-9, "{t:?}");
    }

    #[test]
    fn a_cartesian_line_cruises_through_its_knots() {
        // 10 knots over 0.2 m of gripper travel at 0.1 m/s with generous joint limits: close to 2 s
        // plus the ramps, and it does not stop at every knot.
        let knots: Vec<Vec<f64>> = (0..11).map(|k| vec![k as f64 * 0.01]).collect();
        let chords = vec![0.02; 10];
        let lim = Limits { velocity: &[10.0], acceleration: 10.0, cartesian_speed: Some(0.1), stop_at_knots: false };
        let t = parameterise(&knots, &chords, &lim);
        assert!(t[10] > 2.0 && t[10] < 2.2, "{t:?}");
        let stop = parameterise(&knots, &chords, &Limits { stop_at_knots: true, ..lim });
        assert!(stop[10] > t[10]);
        assert!(t.windows(2).all(|w| w[1] >= w[0]));
    }
}
