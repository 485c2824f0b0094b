//! Only verified plans run: a compiled plan loaded from disk runs on a backend that counts every
//! command; the same plan tampered with (a joint of step 3 beyond its limit, with its digest
//! recomputed) is refused when the library loads it, so the backend receives nothing at all; a
//! plan verified for another workcell stops before the first command.

use drape_robot::{DOF, Joints};
use std::path::Path;
use std::sync::OnceLock;

use drape_compiler::plan::{Action, GripperCommand, Plan, Trajectory};
use drape_compiler::{Options, Target, compile};
use drape_core::Arm;
use drape_robot::CameraRole;
use drape_runtime::{
    BackendError, CameraFrame, Executor, ExecutorOptions, FineTuneMode, GripperState, Library, Outcome, RobotBackend,
    RobotState, Tolerances, TraceWriter,
};

fn target() -> &'static Target {
    static T: OnceLock<Target> = OnceLock::new();
    T.get_or_init(|| {
        Target::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../strategies/workcell.ron")).expect("workcell")
    })
}

fn towel3() -> Plan {
    static P: OnceLock<Plan> = OnceLock::new();
    P.get_or_init(|| {
        let lib = Path::new(env!("CARGO_MANIFEST_DIR")).join("../strategies/towel/3.drape");
        let c = compile(&[lib], &Options::default(), target());
        c.plans.into_iter().find(|p| p.header.strategy.to_string() == "towel/3").expect("towel/3 compiles")
    })
    .clone()
}

/// Does what it is told and counts it.
struct Counting {
    joints: drape_compiler::plan::PerArm<Joints>,
    commands: usize,
    time: f64,
}

impl RobotBackend for Counting {
    fn name(&self) -> &'static str {
        "counting"
    }
    fn state(&mut self) -> Result<RobotState, BackendError> {
        let g = GripperState { opening: 1.0, gripping: false, moving: false };
        Ok(RobotState {
            time: self.time,
            joints: self.joints,
            grippers: drape_compiler::plan::PerArm { left: g, right: g },
        })
    }
    fn follow(&mut self, t: &Trajectory, _: &Tolerances) -> Result<RobotState, BackendError> {
        self.commands += 1;
        for arm in t.arms() {
            *self.joints.get_mut(arm) = t.points.last().unwrap().arm(arm).unwrap().joints;
        }
        self.time += t.duration();
        self.state()
    }
    fn gripper(&mut self, _: Arm, _: GripperCommand, _: &Tolerances) -> Result<GripperState, BackendError> {
        self.commands += 1;
        Ok(GripperState { opening: 1.0, gripping: false, moving: false })
    }
    fn depth_frame(&mut self, _: CameraRole) -> Result<CameraFrame, BackendError> {
        Err(BackendError::Disconnected("no camera".into()))
    }
    fn hold(&mut self) -> Result<(), BackendError> {
        Ok(())
    }
    fn verifies_grasps(&self) -> bool {
        false
    }
}

/// Saves `plan`, loads the folder as `drape run --plans` does, and runs towel/3 if the library has
/// it: (commands the backend received, outcome, the library's refusal).
fn load_and_run(plan: &Plan) -> (usize, Option<Outcome>, Option<String>) {
    let dir = tempfile::tempdir().unwrap();
    plan.save(&dir.path().join("towel-3.plan.ron")).unwrap();
    let (lib, _) = Library::load_dir(dir.path(), target()).unwrap();
    let id = "towel/3".parse().unwrap();
    let mut backend = Counting { joints: plan.start.joints, commands: 0, time: 0.0 };
    let Some(verified) = lib.get(id) else {
        return (backend.commands, None, lib.refusal(id).map(str::to_string));
    };
    let mut trace = TraceWriter::create(&dir.path().join("t.jsonl")).unwrap();
    let opts = ExecutorOptions { fine_tune_mode: FineTuneMode::Designed, ..ExecutorOptions::default() };
    let exec = Executor::new(verified, &target().robot, &target().workcell, opts).run(&mut backend, &mut trace);
    (backend.commands, Some(exec.outcome), None)
}

#[test]
fn a_compiled_plan_from_disk_runs() {
    let (commands, outcome, refusal) = load_and_run(&towel3());
    assert_eq!(refusal, None);
    assert_eq!(outcome, Some(Outcome::Completed));
    assert!(commands > 10, "{commands} commands");
}

#[test]
fn corruption_at_step_3_is_refused_before_step_0_runs() {
    let mut p = towel3();
    let (s, a) = p
        .steps
        .iter()
        .enumerate()
        .skip(3)
        .find_map(|(s, step)| step.actions.iter().position(|a| matches!(a, Action::Move(_))).map(|a| (s, a)))
        .expect("a motion at step 3 or later");
    let Action::Move(t) = &mut p.steps[s].actions[a] else { unreachable!() };
    let arm = t.arms()[0];
    let w = t.points.last_mut().unwrap();
    let point = match arm {
        Arm::Left => w.left.as_mut(),
        Arm::Right => w.right.as_mut(),
    };
    point.unwrap().joints[1] = -3.0;
    p.seal();
    let (commands, outcome, refusal) = load_and_run(&p);
    assert_eq!(commands, 0, "the backend received commands");
    assert_eq!(outcome, None);
    let reason = refusal.expect("refused");
    assert!(reason.contains(&format!("step {s}")) && reason.contains("beyond its lower limit"), "{reason}");
}

#[test]
fn a_plan_verified_for_another_workcell_stops_before_the_first_command() {
    let verified = drape_compiler::verify(towel3(), target(), &Default::default()).expect("verifies");
    let mut other = target().workcell.clone();
    other.table.friction = 0.4;
    let mut backend = Counting { joints: verified.start.joints, commands: 0, time: 0.0 };
    let dir = tempfile::tempdir().unwrap();
    let mut trace = TraceWriter::create(&dir.path().join("t.jsonl")).unwrap();
    let opts = ExecutorOptions { fine_tune_mode: FineTuneMode::Designed, ..ExecutorOptions::default() };
    let exec = Executor::new(&verified, &target().robot, &other, opts).run(&mut backend, &mut trace);
    let Outcome::Aborted { step: None, reason } = &exec.outcome else { panic!("{exec:?}") };
    assert!(reason.contains("verified against another"), "{reason}");
    assert_eq!(backend.commands, 0);
}

// ------------------------------------------------------------------------------ random edits

/// What the backend was told: each trajectory's final joints per arm, and each gripper command.
#[derive(Debug, Clone, PartialEq)]
enum Sent {
    Move(Vec<(Arm, Joints)>),
    Gripper,
}

/// Like [`Counting`], keeping what it was told.
struct Recording {
    inner: Counting,
    sent: Vec<Sent>,
}

impl RobotBackend for Recording {
    fn name(&self) -> &'static str {
        "recording"
    }
    fn state(&mut self) -> Result<RobotState, BackendError> {
        self.inner.state()
    }
    fn follow(&mut self, t: &Trajectory, tol: &Tolerances) -> Result<RobotState, BackendError> {
        let last = t.points.last().unwrap();
        self.sent.push(Sent::Move(t.arms().into_iter().map(|a| (a, last.arm(a).unwrap().joints)).collect()));
        self.inner.follow(t, tol)
    }
    fn gripper(&mut self, arm: Arm, c: GripperCommand, tol: &Tolerances) -> Result<GripperState, BackendError> {
        self.sent.push(Sent::Gripper);
        self.inner.gripper(arm, c, tol)
    }
    fn depth_frame(&mut self, c: CameraRole) -> Result<CameraFrame, BackendError> {
        self.inner.depth_frame(c)
    }
    fn hold(&mut self) -> Result<(), BackendError> {
        self.inner.hold()
    }
    fn verifies_grasps(&self) -> bool {
        false
    }
}

/// Loads `plan` through the file format and the library, and runs it if the library takes it:
/// `None` when it is refused (nothing can be sent), else what was sent.
fn sent_by(plan: &Plan, start: drape_compiler::plan::PerArm<Joints>) -> Option<Vec<Sent>> {
    let read = Plan::from_ron(&plan.to_ron(), Path::new("edited.plan.ron")).ok()?;
    let (lib, _) = Library::from_plans([("edited.plan.ron".into(), read)], target());
    let verified = lib.get("towel/3".parse().unwrap())?;
    let dir = tempfile::tempdir().unwrap();
    let mut trace = TraceWriter::create(&dir.path().join("t.jsonl")).unwrap();
    let mut backend = Recording { inner: Counting { joints: start, commands: 0, time: 0.0 }, sent: Vec::new() };
    let opts = ExecutorOptions { fine_tune_mode: FineTuneMode::Designed, ..ExecutorOptions::default() };
    Executor::new(verified, &target().robot, &target().workcell, opts).run(&mut backend, &mut trace);
    Some(backend.sent)
}

/// JSON pointers of every number in `v`.
fn numbers(v: &serde_json::Value, at: String, out: &mut Vec<String>) {
    match v {
        serde_json::Value::Number(_) => out.push(at),
        serde_json::Value::Array(a) => a.iter().enumerate().for_each(|(i, x)| numbers(x, format!("{at}/{i}"), out)),
        serde_json::Value::Object(o) => o.iter().for_each(|(k, x)| numbers(x, format!("{at}/{k}"), out)),
        _ => {}
    }
}

fn equivalent(a: &[Sent], b: &[Sent]) -> bool {
    // The same commands; joints within what the verifier's 0.1 mm kinematic tolerance allows.
    a.len() == b.len()
        && a.iter().zip(b).all(|(x, y)| match (x, y) {
            (Sent::Move(p), Sent::Move(q)) => {
                p.len() == q.len()
                    && p.iter()
                        .zip(q)
                        .all(|((a1, j1), (a2, j2))| a1 == a2 && (0..DOF).all(|i| (j1[i] - j2[i]).abs() <= 1e-3))
            }
            (Sent::Gripper, Sent::Gripper) => true,
            _ => false,
        })
}

mod edits {
    use proptest::prelude::*;

    use super::*;

    fn original() -> &'static (Plan, Vec<String>, Vec<Sent>) {
        static O: OnceLock<(Plan, Vec<String>, Vec<Sent>)> = OnceLock::new();
        O.get_or_init(|| {
            let plan = towel3();
            let mut pointers = Vec::new();
            numbers(&serde_json::to_value(&plan).unwrap(), String::new(), &mut pointers);
            let sent = sent_by(&plan, plan.start.joints).expect("the compiled plan runs");
            (plan, pointers, sent)
        })
    }

    /// One edit: a number changed (a tiny, small or large step, a sign, a scale, a huge value), an
    /// action deleted or duplicated, or two arms swapped in a gripper command.
    #[derive(Debug, Clone)]
    enum Edit {
        Number { which: prop::sample::Index, how: u8, step: f64 },
        DeleteAction { which: prop::sample::Index },
        DuplicateAction { which: prop::sample::Index },
    }

    fn edit() -> impl Strategy<Value = Edit> {
        prop_oneof![
            8 => (any::<prop::sample::Index>(), 0u8..6, prop::sample::select(vec![1e-12, 1e-7, 1e-4, 1e-2, 0.3, 3.0, 100.0]))
                .prop_map(|(which, how, step)| Edit::Number { which, how, step }),
            1 => any::<prop::sample::Index>().prop_map(|which| Edit::DeleteAction { which }),
            1 => any::<prop::sample::Index>().prop_map(|which| Edit::DuplicateAction { which }),
        ]
    }

    fn apply(plan: &Plan, pointers: &[String], e: &Edit) -> Option<Plan> {
        let mut json = serde_json::to_value(plan).unwrap();
        match e {
            Edit::Number { which, how, step } => {
                let at = which.get(pointers);
                let v = json.pointer_mut(at).unwrap();
                let x = v.as_f64().unwrap();
                let y = match how {
                    0 => x + step,
                    1 => x - step,
                    2 => -x,
                    3 => x * step,
                    4 => 0.0,
                    _ => 1e300,
                };
                *v = serde_json::json!(y);
                // Integers that became fractions are not a plan: refused when read.
                serde_json::from_value(json).ok()
            }
            Edit::DeleteAction { which } | Edit::DuplicateAction { which } => {
                let mut p = plan.clone();
                let places: Vec<(usize, usize)> =
                    p.steps.iter().enumerate().flat_map(|(s, st)| (0..st.actions.len()).map(move |a| (s, a))).collect();
                let (s, a) = *which.get(&places);
                if matches!(e, Edit::DeleteAction { .. }) {
                    p.steps[s].actions.remove(a);
                } else {
                    let dup = p.steps[s].actions[a].clone();
                    p.steps[s].actions.insert(a, dup);
                }
                Some(p)
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 64, .. ProptestConfig::default() })]

        /// Any edit of a compiled plan, with or without a recomputed digest, is refused before a
        /// command is sent, or sends the same commands as the plan the compiler wrote.
        #[test]
        fn random_edits_are_refused_or_change_nothing(e in edit(), reseal in any::<bool>()) {
            let (plan, pointers, sent) = original();
            let Some(mut edited) = apply(plan, pointers, &e) else { return Ok(()) };
            if reseal {
                edited.seal();
            }
            if let Some(now) = sent_by(&edited, plan.start.joints) {
                let at = match &e {
                    Edit::Number { which, .. } => which.get(pointers).as_str(),
                    _ => "",
                };
                prop_assert!(
                    equivalent(sent, &now),
                    "{e:?} at {at:?} (resealed: {reseal}) was accepted and sends other commands"
                );
                if !reseal {
                    prop_assert!(edited == *plan, "{e:?} was accepted with its old digest");
                }
            }
        }
    }
}
