//! `cargo bench -p drape-robot --bench ik`: IK on 10,000 random reachable poses (FK of random in-limit joints, fixed
//! seed; random solver seeds), drape's solver beside the `k` crate's Jacobian IK on the same poses and the same
//! chain data, plus FK, Jacobian and collision-check timings. Prints figures; one core, no threads.
//!
//! `DRAPE_IK_POSES=N` changes the number of poses (e.g. for a quick look); `DRAPE_IK_ITERS=N` the solver's
//! iterations per attempt (for tuning).

use std::hint::black_box;
use std::time::Instant;

use drape_robot::rng::SplitMix64;
use drape_robot::{Arm, Chain, CollisionModel, DOF, IkOptions, IkTarget, JointKind, Joints, Robot, Workcell};

const POS_TOL: f64 = 1e-4;

/// This thread's time on a CPU so far, ns (Linux `/proc/thread-self/schedstat`): on a shared, loaded machine the
/// wall clock also counts time spent waiting for a core, this does not.
fn cpu_ns() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    s.split_whitespace().next()?.parse().ok()
}

/// Mean on-CPU microseconds per item between two `cpu_ns` readings.
fn cpu_us(start: Option<u64>, n: usize) -> String {
    match (start, cpu_ns()) {
        (Some(a), Some(b)) => format!("{:.2} us", (b - a) as f64 / 1e3 / n as f64),
        _ => "n/a".into(),
    }
}
const ROT_TOL_DEG: f64 = 0.1;

fn random_q(chain: &Chain, rng: &mut SplitMix64) -> Joints {
    std::array::from_fn(|i| rng.uniform(chain.lower()[i], chain.upper()[i]))
}

fn ok(chain: &Chain, q: &Joints, goal: &drape_robot::nalgebra::Isometry3<f64>) -> bool {
    let got = chain.fk(q);
    chain.within_limits(q)
        && (got.translation.vector - goal.translation.vector).norm() <= POS_TOL
        && got.rotation.angle_to(&goal.rotation) <= ROT_TOL_DEG.to_radians()
}

struct Stats {
    name: String,
    solved: usize,
    times_us: Vec<f64>,
    cpu: String,
}

impl Stats {
    fn print(&mut self, n: usize) {
        self.times_us.sort_by(f64::total_cmp);
        let mean = self.times_us.iter().sum::<f64>() / self.times_us.len() as f64;
        let median = self.times_us[self.times_us.len() / 2];
        let p99 = self.times_us[(self.times_us.len() * 99) / 100];
        println!(
            "{:<34} solved {:>5}/{n} = {:>7.3}%   mean {:>9.2} us   median {:>8.2} us   p99 {:>9.2} us   \
             mean on-CPU {}",
            self.name,
            self.solved,
            100.0 * self.solved as f64 / n as f64,
            mean,
            median,
            p99,
            self.cpu
        );
    }
}

/// The same chain in `k` (its own nalgebra 0.30 types), from drape's imported description.
fn k_chain(robot: &Robot, side: Arm) -> k::SerialChain<f64> {
    use k::nalgebra as kna;
    let arm = robot.description().arm(side).unwrap();
    let mut nodes: Vec<k::Node<f64>> = Vec::new();
    for link in &arm.links {
        let [x, y, z] = link.joint.origin.xyz;
        let [r, p, yaw] = link.joint.origin.rpy;
        let origin = kna::Isometry3::from_parts(
            kna::Translation3::new(x, y, z),
            kna::UnitQuaternion::from_euler_angles(r, p, yaw),
        );
        let builder = k::NodeBuilder::new().name(&link.joint.name).origin(origin);
        let node = match link.joint.kind {
            JointKind::Fixed => builder.joint_type(k::JointType::Fixed).into_node(),
            JointKind::Revolute { axis, limits } => builder
                .joint_type(k::JointType::Rotational {
                    axis: kna::Unit::new_normalize(kna::Vector3::new(axis[0], axis[1], axis[2])),
                })
                .limits(Some(k::joint::Range::new(limits.lower, limits.upper)))
                .into_node(),
        };
        if let Some(parent) = nodes.last() {
            node.set_parent(parent);
        }
        nodes.push(node);
    }
    let tool = k::NodeBuilder::new()
        .name("tool")
        .translation(kna::Translation3::new(0.0, 0.0, robot.tool_offset()))
        .into_node();
    tool.set_parent(nodes.last().unwrap());
    nodes.push(tool);
    k::SerialChain::new_unchecked(k::Chain::from_nodes(nodes))
}

fn main() {
    let n: usize = std::env::var("DRAPE_IK_POSES").ok().and_then(|s| s.parse().ok()).unwrap_or(10_000);
    let robot = Robot::baxter();
    let side = Arm::Left;
    let chain = robot.arm(side);
    let mut rng = SplitMix64::new(20_240_601);
    let goals: Vec<_> = (0..n).map(|_| chain.fk(&random_q(chain, &mut rng))).collect();
    let seeds: Vec<Joints> = (0..n).map(|_| random_q(chain, &mut rng)).collect();
    println!("Baxter {side} arm, {n} random reachable poses, tolerance {POS_TOL} m / {ROT_TOL_DEG} deg, random seeds");

    // drape, from a random seed with seeded restarts.
    let mut st =
        Stats { name: "drape (DLS + restarts)".into(), solved: 0, times_us: Vec::with_capacity(n), cpu: String::new() };
    let iters: Option<u32> = std::env::var("DRAPE_IK_ITERS").ok().and_then(|s| s.parse().ok());
    let mut restarts = 0u64;
    let mut iterations = 0u64;
    let c0 = cpu_ns();
    for (i, (goal, seed)) in goals.iter().zip(&seeds).enumerate() {
        let mut opts = IkOptions { rng_seed: i as u64, ..IkOptions::default() };
        if let Some(n) = iters {
            opts.max_iterations = n;
        }
        let t = Instant::now();
        let r = chain.solve_ik(&IkTarget::full(*goal), seed, &opts);
        st.times_us.push(t.elapsed().as_secs_f64() * 1e6);
        if let Ok(s) = r {
            if ok(chain, &s.joints, goal) {
                st.solved += 1;
            }
            restarts += s.restarts as u64;
            iterations += s.iterations as u64;
        }
    }
    st.cpu = cpu_us(c0, n);
    st.print(n);
    println!(
        "{:<34} {:.3} restarts and {:.1} iterations per solved pose",
        "",
        restarts as f64 / st.solved.max(1) as f64,
        iterations as f64 / st.solved.max(1) as f64
    );

    // drape, seeded near the answer (a path's previous waypoint): the compiler's common case.
    let mut st2 = Stats {
        name: "drape, seed 0.02 rad from answer".into(),
        solved: 0,
        times_us: Vec::with_capacity(n),
        cpu: String::new(),
    };
    let mut rng2 = SplitMix64::new(7);
    let mut near = Vec::with_capacity(n);
    let mut rng3 = SplitMix64::new(20_240_601);
    for _ in 0..n {
        let q = random_q(chain, &mut rng3);
        let s: Joints = chain.clamp(&std::array::from_fn(|i| q[i] + rng2.uniform(-0.02, 0.02)));
        near.push(s);
    }
    let opts = IkOptions { closest_to_seed: true, ..IkOptions::default() };
    let c0 = cpu_ns();
    for (goal, seed) in goals.iter().zip(&near) {
        let t = Instant::now();
        let r = chain.solve_ik(&IkTarget::full(*goal), seed, &opts);
        st2.times_us.push(t.elapsed().as_secs_f64() * 1e6);
        if r.is_ok_and(|s| ok(chain, &s.joints, goal)) {
            st2.solved += 1;
        }
    }
    st2.cpu = cpu_us(c0, n);
    st2.print(n);

    // k's Jacobian IK on the same poses and seeds.
    let kc = k_chain(&robot, side);
    {
        // Same model: k's FK at random joints agrees with drape's.
        let q = random_q(chain, &mut rng);
        kc.set_joint_positions_clamped(&q);
        let kt = kc.end_transform();
        let dt = chain.fk(&q);
        let d = ((kt.translation.vector.x - dt.translation.vector.x).powi(2)
            + (kt.translation.vector.y - dt.translation.vector.y).powi(2)
            + (kt.translation.vector.z - dt.translation.vector.z).powi(2))
        .sqrt();
        assert!(d < 1e-9, "k's chain differs from drape's by {d} m");
    }
    let solver = k::JacobianIkSolver::new(POS_TOL, ROT_TOL_DEG.to_radians(), 0.5, 100);
    let mut sk = Stats {
        name: "k 0.32 JacobianIkSolver".into(),
        solved: 0,
        times_us: Vec::with_capacity(n),
        cpu: String::new(),
    };
    let c0 = cpu_ns();
    for (goal, seed) in goals.iter().zip(&seeds) {
        use k::InverseKinematicsSolver;
        use k::nalgebra as kna;
        let g = kna::Isometry3::from_parts(
            kna::Translation3::new(goal.translation.vector.x, goal.translation.vector.y, goal.translation.vector.z),
            kna::UnitQuaternion::from_quaternion(kna::Quaternion::new(
                goal.rotation.w,
                goal.rotation.i,
                goal.rotation.j,
                goal.rotation.k,
            )),
        );
        kc.set_joint_positions_clamped(seed);
        let t = Instant::now();
        let r = solver.solve(&kc, &g);
        sk.times_us.push(t.elapsed().as_secs_f64() * 1e6);
        if r.is_ok() {
            let q: Vec<f64> = kc.joint_positions();
            let q: Joints = q.try_into().unwrap();
            if ok(chain, &q, goal) {
                sk.solved += 1;
            }
        }
    }
    sk.cpu = cpu_us(c0, n);
    sk.print(n);

    // Primitive timings.
    let qs: Vec<Joints> = (0..10_000).map(|_| random_q(chain, &mut rng)).collect();
    let reps = 20;
    let c0 = cpu_ns();
    let t = Instant::now();
    for _ in 0..reps {
        for q in &qs {
            black_box(chain.fk_frame(black_box(q)));
        }
    }
    let fk_ns = t.elapsed().as_secs_f64() * 1e9 / (reps * qs.len()) as f64;
    let fk_cpu = cpu_us(c0, reps * qs.len());
    let c0 = cpu_ns();
    let t = Instant::now();
    for _ in 0..reps {
        for q in &qs {
            black_box(chain.fk_jacobian(black_box(q)));
        }
    }
    let jac_ns = t.elapsed().as_secs_f64() * 1e9 / (reps * qs.len()) as f64;
    let jac_cpu = cpu_us(c0, reps * qs.len());
    println!("FK (gripper frame)                 {fk_ns:>8.1} ns wall, on-CPU {fk_cpu}");
    println!("FK + geometric Jacobian (6x{DOF})     {jac_ns:>8.1} ns wall, on-CPU {jac_cpu}");

    let model = CollisionModel::with_workcell(&robot, &Workcell::default_lab());
    let right = robot.arm(Arm::Right);
    let pairs: Vec<(Joints, Joints)> =
        (0..2000).map(|_| (random_q(chain, &mut rng), random_q(right, &mut rng))).collect();
    let mut colliding = 0;
    let c0 = cpu_ns();
    let t = Instant::now();
    for (l, r) in &pairs {
        if !model.colliding_pairs(l, r).is_empty() {
            colliding += 1;
        }
    }
    let full_us = t.elapsed().as_secs_f64() * 1e6 / pairs.len() as f64;
    let full_cpu = cpu_us(c0, pairs.len());
    let t = Instant::now();
    for (l, r) in &pairs {
        black_box(model.in_collision(l, r));
    }
    let any_us = t.elapsed().as_secs_f64() * 1e6 / pairs.len() as f64;
    let t = Instant::now();
    for (l, r) in &pairs {
        black_box(model.min_distance(l, r, 0.02));
    }
    let md_us = t.elapsed().as_secs_f64() * 1e6 / pairs.len() as f64;
    // Realistic poses: both arms in front of the robot, over the table.
    let home: (Joints, Joints) =
        ([-0.08, -1.0, -1.19, 1.94, 0.67, 1.03, -0.5], [0.08, -1.0, 1.19, 1.94, -0.67, 1.03, 0.5]);
    let c0 = cpu_ns();
    let t = Instant::now();
    for _ in 0..2000 {
        black_box(model.colliding_pairs(black_box(&home.0), black_box(&home.1)));
    }
    let home_us = t.elapsed().as_secs_f64() * 1e6 / 2000.0;
    let home_cpu = cpu_us(c0, 2000);
    println!(
        "collision, all pairs ({} pairs)   {full_us:>8.2} us per check at random joints ({colliding}/{} colliding), \
         on-CPU {full_cpu}",
        model.pair_count(),
        pairs.len()
    );
    println!("collision, all pairs, untucked pose  {home_us:>8.2} us, on-CPU {home_cpu}");
    println!("collision, any (early exit)        {any_us:>8.2} us");
    println!("min_distance, 2 cm margin          {md_us:>8.2} us");
}
