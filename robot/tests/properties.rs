//! Property tests: mirror symmetry, FK of IK round trips, the Jacobian against finite differences, limits.

use drape_robot::nalgebra::{Matrix3, Vector3};
use drape_robot::{Arm, Chain, DOF, IkOptions, IkTarget, Joints, Robot};
use proptest::prelude::*;

fn robot() -> &'static Robot {
    static R: std::sync::OnceLock<Robot> = std::sync::OnceLock::new();
    R.get_or_init(Robot::baxter)
}

/// In-limit joints from unit-interval draws.
fn joints(chain: &Chain, u: [f64; DOF]) -> Joints {
    std::array::from_fn(|i| chain.lower()[i] + u[i] * (chain.upper()[i] - chain.lower()[i]))
}

fn unit7() -> impl Strategy<Value = [f64; DOF]> {
    proptest::array::uniform7(0.0f64..1.0)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, .. ProptestConfig::default() })]

    #[test]
    fn right_arm_is_the_left_arm_mirrored(u in unit7()) {
        let (left, right) = (robot().arm(Arm::Left), robot().arm(Arm::Right));
        let q = joints(left, u);
        // Mirroring in the x-z plane flips the roll joints (s0, e0, w0, w2) and keeps the pitch joints.
        let m: Joints = [-q[0], q[1], -q[2], q[3], -q[4], q[5], -q[6]];
        prop_assume!(right.within_limits(&m));
        let (tl, tr) = (left.fk(&q), right.fk(&m));
        let (pl, pr) = (tl.translation.vector, tr.translation.vector);
        prop_assert!((pl - Vector3::new(pr.x, -pr.y, pr.z)).norm() < 1e-5, "{pl:?} vs {pr:?}");
        let flip = Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, 1.0));
        let mirrored = flip * tl.rotation.to_rotation_matrix().matrix() * flip;
        let rr = *tr.rotation.to_rotation_matrix().matrix();
        // Conjugation by the reflection: quaternion (x, y, z, w) becomes (-x, y, -z, w).
        let d = (mirrored - rr).norm();
        prop_assert!(d < 1e-5, "rotation differs from the mirror image by {d}");
    }

    #[test]
    fn fk_of_ik_round_trips_within_limits(u in unit7(), s in unit7(), rng_seed in 0u64..1000, side in 0usize..2) {
        let chain = robot().arm(Arm::BOTH[side]);
        let goal = chain.fk(&joints(chain, u));
        let opts = IkOptions { rng_seed, ..IkOptions::default() };
        let sol = chain.solve_ik(&IkTarget::full(goal), &joints(chain, s), &opts);
        let sol = match sol { Ok(s) => s, Err(e) => return Err(TestCaseError::fail(e.to_string())) };
        prop_assert!(chain.within_limits(&sol.joints), "{:?}", sol.joints);
        let got = chain.fk(&sol.joints);
        prop_assert!((got.translation.vector - goal.translation.vector).norm() <= 1e-4);
        prop_assert!(got.rotation.angle_to(&goal.rotation) <= 0.1f64.to_radians());
        prop_assert!((sol.position_error - (got.translation.vector - goal.translation.vector).norm()).abs() < 1e-9);
    }

    #[test]
    fn jacobian_matches_finite_differences(u in unit7(), side in 0usize..2) {
        let chain = robot().arm(Arm::BOTH[side]);
        let q = joints(chain, u);
        let j = chain.jacobian(&q);
        let h = 1e-6;
        for i in 0..DOF {
            let (mut qp, mut qm) = (q, q);
            qp[i] += h;
            qm[i] -= h;
            let (tp, tm) = (chain.fk_frame(&qp), chain.fk_frame(&qm));
            let lin = (tp.p - tm.p) / (2.0 * h);
            // Angular velocity from the skew part of Rp Rm^T (exact to second order for tiny angles, unlike acos).
            let m = tp.r * tm.r.transpose();
            let ang = Vector3::new(m[(2, 1)] - m[(1, 2)], m[(0, 2)] - m[(2, 0)], m[(1, 0)] - m[(0, 1)]) / (4.0 * h);
            for k in 0..3 {
                prop_assert!((j[(k, i)] - lin[k]).abs() < 1e-6, "d p{k}/d q{i}: {} vs {}", j[(k, i)], lin[k]);
                prop_assert!((j[(k + 3, i)] - ang[k]).abs() < 1e-6, "w{k}/d q{i}: {} vs {}", j[(k + 3, i)], ang[k]);
            }
        }
    }

    #[test]
    fn ik_never_leaves_the_limits_even_when_it_fails(x in -1.5f64..1.5, y in -1.5f64..1.5, z in -1.0f64..1.5) {
        let chain = robot().arm(Arm::Left);
        let goal = drape_robot::nalgebra::Isometry3::translation(x, y, z);
        let opts = IkOptions { max_restarts: 3, ..IkOptions::default() };
        let q = match chain.solve_ik(&IkTarget::full(goal), &chain.mid_range(), &opts) {
            Ok(s) => s.joints,
            Err(e) => e.best,
        };
        prop_assert!(chain.within_limits(&q), "{q:?}");
    }
}
