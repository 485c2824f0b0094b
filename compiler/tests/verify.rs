//! The plan verifier: every plan the compiler writes passes it, and every tampered plan of the
//! issue's list is refused with a fault that names where and what (with and without a
//! recomputed digest).

use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::Instant;

use drape_compiler::plan::{Action, Envelope, Plan};
use drape_compiler::verify::{FaultKind, PlanFaults, check};
use drape_compiler::{BackendOptions, Options, Target, compile};

fn library() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../strategies")
}

fn target() -> &'static Target {
    static T: OnceLock<Target> = OnceLock::new();
    T.get_or_init(|| Target::load(&library().join("workcell.ron")).expect("the repository's workcell"))
}

/// The library's plans, compiled once.
fn plans() -> &'static Vec<Plan> {
    static P: OnceLock<Vec<Plan>> = OnceLock::new();
    P.get_or_init(|| {
        let c = compile(&[library()], &Options::default(), target());
        assert!(!c.report.has_errors(), "the library compiles");
        c.plans
    })
}

fn towel3() -> Plan {
    plans().iter().find(|p| p.header.strategy.to_string() == "towel/3").expect("towel/3 is in the library").clone()
}

fn verify(plan: &Plan) -> Result<(), PlanFaults> {
    // Through the file format, as the runtime reads it.
    let text = plan.to_ron();
    let read = Plan::from_ron(&text, Path::new("tampered.plan.ron")).map_err(|e| panic!("{e}")).unwrap();
    check(&read, target(), &BackendOptions::default())
}

fn refused(plan: &Plan, kind: FaultKind) -> PlanFaults {
    let f = verify(plan).expect_err("refused");
    assert!(f.has(kind), "expected a {kind:?} fault, got:\n{}", f.details());
    f
}

/// The first trajectory of the plan at or after step `from` with at least `points` waypoints,
/// as (step, action).
fn find_move(plan: &Plan, from: usize, points: usize) -> (usize, usize) {
    for (s, step) in plan.steps.iter().enumerate().skip(from) {
        for (a, action) in step.actions.iter().enumerate() {
            if matches!(action, Action::Move(t) if t.points.len() >= points) {
                return (s, a);
            }
        }
    }
    panic!("no trajectory")
}

fn sealed(mut p: Plan) -> Plan {
    p.seal();
    p
}

/// The plan with one joint of the second waypoint of the first long trajectory set to `value`.
fn with_joint(joint: usize, value: f64) -> (Plan, usize, usize) {
    let mut p = towel3();
    let (s, a) = find_move(&p, 0, 3);
    let t = traj(&mut p, s, a);
    let arm = t.arms()[0];
    let w = match arm {
        drape_core::Arm::Left => t.points[1].left.as_mut(),
        drape_core::Arm::Right => t.points[1].right.as_mut(),
    };
    w.unwrap().joints[joint] = value;
    (p, s, a)
}

fn traj(plan: &mut Plan, s: usize, a: usize) -> &mut drape_compiler::plan::Trajectory {
    match &mut plan.steps[s].actions[a] {
        Action::Move(t) => t,
        _ => panic!("not a move"),
    }
}

#[test]
fn every_compiled_plan_verifies() {
    let plans = plans();
    let t0 = Instant::now();
    for p in plans {
        if let Err(f) = verify(p) {
            panic!("{}", f.details());
        }
    }
    println!("{} plans verified in {:.2} s", plans.len(), t0.elapsed().as_secs_f64());
}

#[test]
fn a_joint_beyond_its_limit_is_refused_by_the_digest_and_by_the_limits() {
    // left_s1 = -3.0 rad (limit -2.147), hashes unchanged.
    let (p, s, a) = with_joint(1, -3.0);
    let f = refused(&p, FaultKind::Digest);
    assert_eq!(f.code().id(), "E0504");
    assert!(f.has(FaultKind::JointLimit), "{}", f.details());
    // With a recomputed digest, the limit check alone refuses it, and says where and how far.
    let f = refused(&sealed(p), FaultKind::JointLimit);
    assert!(!f.has(FaultKind::Digest));
    assert_eq!(f.code().id(), "E0503");
    let limit = f.faults.iter().find(|x| x.kind == FaultKind::JointLimit).unwrap();
    assert_eq!((limit.step, limit.action, limit.waypoint), (Some(s), Some(a), Some(1)));
    assert!(limit.joint.as_deref().unwrap().ends_with("_s1"), "{limit:?}");
    assert_eq!(limit.found, Some(-3.0));
    assert!((limit.limit.unwrap() + 2.147).abs() < 1e-3, "{limit:?}");
    let text = f.to_string();
    assert!(text.contains("-3 rad is beyond its lower limit -2.147") && text.contains("drape compile"), "{text}");
    // s0 = 5 rad likewise.
    let (p, _, _) = with_joint(0, 5.0);
    refused(&sealed(p), FaultKind::JointLimit);
}

#[test]
fn a_fast_move_is_refused_by_the_velocity_check() {
    // 1.7 rad squeezed into 1 ms: the second waypoint of a free-space move.
    let mut p = towel3();
    let (s, a) = find_move(&p, 0, 2);
    let t = traj(&mut p, s, a);
    let arm = t.arms()[0];
    let first = t.points[0].arm(arm).unwrap().joints;
    let n = t.points.len();
    t.points.truncate(2);
    t.points[1].time = 0.001;
    let w = match arm {
        drape_core::Arm::Left => t.points[1].left.as_mut(),
        drape_core::Arm::Right => t.points[1].right.as_mut(),
    }
    .unwrap();
    w.joints = first;
    w.joints[3] += 1.7;
    assert!(n >= 2);
    let f = refused(&sealed(p), FaultKind::Velocity);
    let v = f.faults.iter().find(|x| x.kind == FaultKind::Velocity).unwrap();
    assert!(v.found.unwrap() > 1000.0 && v.limit.unwrap() < 2.0, "{v:?}");
    // The same move at a plausible speed but too abrupt for the acceleration limit.
    let mut p = towel3();
    let (s, a) = find_move(&p, 0, 2);
    let t = traj(&mut p, s, a);
    for w in t.points.iter_mut() {
        w.time *= 0.5;
    }
    let f = verify(&sealed(p)).expect_err("twice as fast");
    assert!(f.has(FaultKind::Acceleration) || f.has(FaultKind::Velocity), "{}", f.details());
}

#[test]
fn a_widened_envelope_and_a_huge_search_radius_are_refused() {
    let mut p = towel3();
    assert!(!p.fine_tune_slots.is_empty(), "towel/3 fine-tunes a grasp");
    p.fine_tune_slots[0].envelope = Envelope::Sphere { radius: 1.0 };
    let f = refused(&sealed(p), FaultKind::FineTune);
    assert!(f.to_string().contains("the envelope reaches 1 m, more than the 0.3 m"), "{f}");
    // Widened within the bound: the verified samples no longer cover it.
    let mut p = towel3();
    p.fine_tune_slots[0].envelope = Envelope::Box { half_extents: [0.2; 3] };
    let f = refused(&sealed(p), FaultKind::FineTune);
    assert!(f.to_string().contains("no verified sample") || f.to_string().contains("spacing"), "{f}");
    let mut p = towel3();
    p.fine_tune_slots[0].search = Envelope::Sphere { radius: 100.0 };
    let f = refused(&sealed(p), FaultKind::FineTune);
    assert!(f.to_string().contains("search radius is 100 m"), "{f}");
    let mut p = towel3();
    p.fine_tune_slots[0].verified.samples[1].correction[0] += 0.5;
    refused(&sealed(p), FaultKind::FineTune);
}

#[test]
fn samples_that_are_not_the_runtime_s_solution_are_refused() {
    // The gripper turned about its own axis (the wrist roll negated) keeps the position and the
    // pointing direction: a sample of another grasp yaw than the one the runtime solves for.
    for n in [0, 1] {
        let mut p = towel3();
        let sample = &mut p.fine_tune_slots[0].verified.samples[n];
        let last = sample.joints.len() - 1;
        sample.joints[last][6] = -sample.joints[last][6] + 0.5;
        let f = refused(&sealed(p), FaultKind::FineTune);
        let want = if n == 0 { "zero-correction sample is not the designed path" } else { "deg from its orientation" };
        assert!(f.to_string().contains(want), "{f}");
    }
}

#[test]
fn a_joint_edited_to_a_huge_value_anywhere_is_refused_promptly() {
    // Sampling a motion to a joint at 1e300 rad would never end; every such edit is a limit fault.
    let plan = towel3();
    let moves: Vec<(usize, usize)> = plan
        .steps
        .iter()
        .enumerate()
        .flat_map(|(s, st)| {
            (0..st.actions.len()).filter(move |&a| matches!(st.actions[a], Action::Move(_))).map(move |a| (s, a))
        })
        .collect();
    for (s, a) in moves {
        let mut p = plan.clone();
        let Action::Move(t) = &mut p.steps[s].actions[a] else { unreachable!() };
        let k = 1.min(t.points.len() - 1);
        let w = &mut t.points[k];
        let point = w.left.as_mut().or(w.right.as_mut()).expect("an arm");
        point.joints[0] = 1e300;
        let t0 = Instant::now();
        refused(&sealed(p), FaultKind::JointLimit);
        assert!(t0.elapsed().as_secs_f64() < 30.0, "step {s} action {a}: {:?}", t0.elapsed());
    }
}

#[test]
fn a_relabelled_plan_is_refused() {
    let mut p = towel3();
    p.header.strategy = "towel/4".parse().unwrap();
    let f = refused(&sealed(p), FaultKind::Label);
    assert!(f.to_string().contains("towel/4") && f.to_string().contains("towel/3.drape"), "{f}");
    // Relabelled and its source renamed too: its steps still come from towel/3.drape.
    let mut p = towel3();
    p.header.strategy = "towel/4".parse().unwrap();
    p.header.source = p.header.source.with_file_name("4.drape");
    refused(&sealed(p), FaultKind::Label);
}

#[test]
fn empty_and_unfinished_plans_are_refused() {
    let mut p = towel3();
    p.steps.clear();
    p.fine_tune_slots.clear();
    p.header.duration = 0.0;
    let f = refused(&sealed(p), FaultKind::Structure);
    assert!(f.to_string().contains("no steps"), "{f}");
    // The last release removed: the garment is still held at the end.
    let mut p = towel3();
    let last = p.steps.len() - 1;
    let release = p.steps.iter().rposition(|s| s.actions.iter().any(|a| matches!(a, Action::Gripper { .. }))).unwrap();
    assert!(release <= last);
    let step = &mut p.steps[release];
    let g = step.actions.iter().rposition(|a| matches!(a, Action::Gripper { .. })).unwrap();
    step.actions.remove(g);
    refused(&sealed(p), FaultKind::Grippers);
}

#[test]
fn header_values_out_of_range_are_refused() {
    let text = towel3().to_ron();
    // NaN tool offset: through the file, as a hand edit would make it.
    let offset = format!("tool_offset: {}", towel3().header.tool_offset);
    assert!(text.contains(&offset), "{offset}");
    let nan = Plan::from_ron(&text.replacen(&offset, "tool_offset: NaN", 1), Path::new("p")).unwrap();
    let f = check(&sealed(nan), target(), &BackendOptions::default()).unwrap_err();
    assert!(f.has(FaultKind::Header) && f.to_string().contains("tool_offset is NaN m"), "{}", f.details());
    let mut p = towel3();
    p.header.timing.velocity_scale = 100.0;
    let f = refused(&sealed(p), FaultKind::Header);
    assert!(f.to_string().contains("velocity_scale is 100"), "{f}");
    let mut p = towel3();
    p.header.duration = -5.0;
    refused(&sealed(p), FaultKind::Header);
    let mut p = towel3();
    p.steps[1].duration = -1.0;
    refused(&sealed(p), FaultKind::Timing);
    // A negative wait does not even parse as a plan.
    let mut p = towel3();
    p.steps[0].actions.push(Action::Wait { duration: -1.0 });
    assert!(Plan::from_ron(&p.to_ron(), Path::new("p")).is_err());
    // 1e308 s: refused, and printed in scientific notation.
    let mut p = towel3();
    p.header.duration = 1e308;
    let f = refused(&sealed(p), FaultKind::Header);
    assert!(f.to_string().contains("1.000e308") && f.to_string().len() < 2000, "{f}");
}

#[test]
fn a_plan_for_another_robot_or_workcell_is_stale() {
    let mut p = towel3();
    p.header.hashes.workcell = "0".repeat(64);
    let f = refused(&sealed(p), FaultKind::Stale);
    assert_eq!(f.code().id(), "E0505");
}

#[test]
fn corruption_late_in_the_plan_is_found_on_load() {
    // A joint of step 3 beyond its limit: found by the verifier, which runs before any command.
    let mut p = towel3();
    let (s, a) = find_move(&p, 3, 2);
    assert!(s >= 3);
    let t = traj(&mut p, s, a);
    let arm = t.arms()[0];
    let k = t.points.len() - 1;
    match arm {
        drape_core::Arm::Left => t.points[k].left.as_mut(),
        drape_core::Arm::Right => t.points[k].right.as_mut(),
    }
    .unwrap()
    .joints[1] = -3.0;
    let f = refused(&sealed(p), FaultKind::JointLimit);
    assert_eq!(f.faults.iter().find(|x| x.kind == FaultKind::JointLimit).unwrap().step, Some(s));
}

#[test]
fn a_deeply_nested_plan_file_is_an_error_not_a_crash() {
    let deep = format!("(schema: 3, header: {}{})", "[".repeat(20_000), "]".repeat(20_000));
    let e = Plan::from_ron(&deep, Path::new("deep.plan.ron")).unwrap_err();
    assert!(e.to_string().contains("corrupt"), "{e}");
}
