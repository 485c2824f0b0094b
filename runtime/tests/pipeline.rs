//! The simulated pipeline with a perceiver that watches the lift: frames arrive at 10 Hz while
//! the garment is lifted and hangs, and an undecided shape moves nothing.

mod support;

use drape_core::{Arm, Configuration, Shape};
use drape_robot::{CameraRole, Workcell};
use drape_runtime::binding::Gates;
use drape_runtime::perception::{ConfigurationEvidence, ShapeEvidence, Source};
use drape_runtime::run::{Perceiver, RunOptions, run_sim};
use drape_runtime::sim::SimScene;
use drape_runtime::trace::{Record, read_trace};
use drape_runtime::{Library, TraceWriter};

/// Counts frames, sees the garment rise, never decides.
struct Undecided {
    frames: usize,
    heights: Vec<f64>,
}

impl Perceiver for Undecided {
    fn source(&self) -> Source {
        Source::Models
    }
    fn watches_lift(&self) -> bool {
        true
    }
    fn lift_frame(&mut self, world: &drape_sim::World, workcell: &Workcell) -> bool {
        assert!(workcell.camera(CameraRole::Shape).is_some());
        self.frames += 1;
        self.heights.push(world.gripper_pose(Arm::Right).translation.vector.z);
        false
    }
    fn shape(&mut self, _: &SimScene) -> Result<ShapeEvidence, drape_runtime::models::PerceptionError> {
        Ok(ShapeEvidence { source: Source::Models, shape: None, vote_share: 0.0, frames: self.frames })
    }
    fn configuration(
        &mut self,
        _: &SimScene,
        _: &drape_sim::World,
        _: &Workcell,
        _: &ShapeEvidence,
        _: &Gates,
    ) -> Result<ConfigurationEvidence, drape_runtime::models::PerceptionError> {
        Ok(ConfigurationEvidence { source: Source::Models, probabilities: vec![0.02; 50], restricted_to: None })
    }
}

#[test]
fn an_undecided_shape_after_the_lift_moves_nothing() {
    let (robot, cell) = support::robot_cell();
    let start = support::start_joints(&robot);
    let plan = support::grasp_plan(
        &robot,
        start,
        [0.6, 0.15, -0.10],
        support::Envelope::Sphere { radius: 0.02 },
        [0.0; 3],
        0.02,
    );
    let (lib, _) = Library::from_plans([("p".into(), plan)], &support::target());
    let scene = SimScene {
        shape: Shape::Towel,
        garment: drape_sim::GarmentRef::Catalogue(1),
        configuration: Configuration::new(3).unwrap(),
        seed: 3,
        lift_arm: Arm::Right,
    };
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("p.jsonl");
    let mut p = Undecided { frames: 0, heights: Vec::new() };
    let r = run_sim(&scene, &lib, &robot, &cell, &mut p, &RunOptions::default(), TraceWriter::create(&path).unwrap())
        .unwrap();
    // The lift (0.5 m/s, frames every 5 cm) and 6 s of hanging at 10 Hz.
    assert!(p.frames >= 60, "{} frames", p.frames);
    assert!(p.heights.last().unwrap() - p.heights.first().unwrap() > 0.2, "{:?}", p.heights);
    assert_eq!(r.report.outcome, "refused");
    assert_eq!(r.report.perception, "models");
    assert_eq!(r.report.shape, None);
    assert!(r.reason.as_deref().unwrap().contains("unknown shape"), "{r:?}");
    assert!(r.report.coverage_before.is_some() && r.report.plan.is_none());
    let records: Vec<Record> = read_trace(&path).unwrap().lines.into_iter().map(|l| l.record).collect();
    assert!(records.iter().any(|r| matches!(r, Record::Refused(_))));
    assert!(!records.iter().any(|r| matches!(r, Record::SentTrajectory { .. } | Record::SentGripper { .. })));
}
