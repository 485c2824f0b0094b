//! The `csv` backend: the commands the executor sends, written as the thesis's 16-parameter CSV
//! (what `drape export csv` writes, by the compiler's own exporter) for the authors' MoveIt
//! scripts.
//!
//! Nothing is measured here: the state it reports is what was commanded, it has no camera (run
//! the executor with [`crate::FineTuneMode::Designed`]) and it cannot tell whether a grasp
//! caught anything ([`RobotBackend::verifies_grasps`] is `false`), which the executor traces.

use drape_robot::Joints;
use std::path::{Path, PathBuf};

use drape_compiler::plan::{Action, GripperCommand, PerArm, Plan, Step, StepKind, Trajectory};
use drape_core::Arm;
use drape_robot::CameraRole;

use crate::backend::{BackendError, CameraFrame, GripperState, RobotBackend, RobotState, Tolerances};

/// Records commands; [`CsvBackend::finish`] writes the CSV.
#[derive(Debug, Clone)]
pub struct CsvBackend {
    recorded: Plan,
    joints: PerArm<Joints>,
    grippers: PerArm<GripperState>,
    time: f64,
}

impl CsvBackend {
    /// A recorder for a run of `plan` (its start state is the CSV's first row).
    pub fn new(plan: &Plan) -> CsvBackend {
        let mut recorded = plan.clone();
        let mut step = plan.steps.first().cloned().unwrap_or_else(|| Step {
            index: 0,
            kind: StepKind::Move,
            label: String::new(),
            span: drape_compiler::plan::SourceSpan {
                file: PathBuf::new(),
                line: 1,
                column: 1,
                end_line: 1,
                end_column: 1,
                called_from: None,
            },
            start_time: 0.0,
            duration: 0.0,
            actions: Vec::new(),
        });
        step.index = 0;
        step.label = "commands sent".into();
        step.actions.clear();
        recorded.steps = vec![step];
        recorded.fine_tune_slots.clear();
        let open = GripperState { opening: 1.0, gripping: false, moving: false };
        let holding = GripperState { opening: 0.0, gripping: true, moving: false };
        let grippers = match plan.start.holding {
            Arm::Left => PerArm { left: holding, right: open },
            Arm::Right => PerArm { left: open, right: holding },
        };
        CsvBackend { recorded, joints: plan.start.joints, grippers, time: 0.0 }
    }

    /// The CSV of everything sent so far.
    pub fn csv(&self) -> String {
        drape_compiler::export_csv(&self.recorded)
    }

    /// Writes the CSV atomically to `path`.
    pub fn finish(&self, path: &Path) -> std::io::Result<()> {
        drape_core::write_atomic(path, self.csv().as_bytes())
    }

    fn push(&mut self, action: Action) {
        if let Some(step) = self.recorded.steps.first_mut() {
            step.actions.push(action);
        }
    }
}

impl RobotBackend for CsvBackend {
    fn name(&self) -> &'static str {
        "csv"
    }

    fn state(&mut self) -> Result<RobotState, BackendError> {
        Ok(RobotState { time: self.time, joints: self.joints, grippers: self.grippers })
    }

    fn follow(&mut self, trajectory: &Trajectory, _: &Tolerances) -> Result<RobotState, BackendError> {
        if let Some(last) = trajectory.points.last() {
            for arm in trajectory.arms() {
                if let Some(p) = last.arm(arm) {
                    *self.joints.get_mut(arm) = p.joints;
                }
            }
        }
        self.time += trajectory.duration();
        self.push(Action::Move(trajectory.clone()));
        self.state()
    }

    fn gripper(&mut self, arm: Arm, command: GripperCommand, _: &Tolerances) -> Result<GripperState, BackendError> {
        let g = match command {
            GripperCommand::Close => GripperState { opening: 0.0, gripping: true, moving: false },
            GripperCommand::Open => GripperState { opening: 1.0, gripping: false, moving: false },
        };
        *self.grippers.get_mut(arm) = g;
        self.push(Action::Gripper { arm, command });
        Ok(g)
    }

    fn depth_frame(&mut self, _: CameraRole) -> Result<CameraFrame, BackendError> {
        Err(BackendError::Unsupported {
            backend: "csv",
            what: "capture depth frames (fine-tune at the designed points)".into(),
        })
    }

    fn hold(&mut self) -> Result<(), BackendError> {
        Ok(())
    }

    fn verifies_grasps(&self) -> bool {
        false
    }
}
