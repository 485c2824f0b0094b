//! The simulated Baxter: gripper scripts, empty grasps, and the scripted towel flattening.

use std::sync::Arc;

use drape_core::{Arm, Shape};
use drape_robot::Workcell;
use drape_sim::baxter::{GripperAction, GripperEvent, GripperScript, NearestPoint, PoseSample, down_pose, execute};
use drape_sim::camera::Noise;
use drape_sim::scene::{self, job_rng};
use drape_sim::{GarmentSpec, SceneOptions};

#[test]
fn closing_on_nothing_is_reported_and_a_grasp_lifts_cloth() {
    let cell = Workcell::default_lab();
    let garment = Arc::new(GarmentSpec::get(Shape::Towel, 4).unwrap().build().unwrap());
    let opts = SceneOptions { drop_time: 0.8, ..SceneOptions::default() };
    let mut world = scene::drop_crumpled(garment, &cell, &opts, &mut job_rng(3, &[])).unwrap();
    let p = world.positions()[0];
    let on = [p.x, p.y, p.z];
    let off = [0.3, 0.6, 0.2];
    let s = |t: f64, q: [f64; 3]| PoseSample { t, pose: down_pose(q) };
    let script = GripperScript {
        right: vec![s(0.0, on), s(0.3, on), s(1.3, [on[0], on[1], on[2] + 0.3])],
        left: vec![s(0.0, off)],
        events: vec![
            GripperEvent::at(0.1, Arm::Right, GripperAction::Close),
            GripperEvent::at(0.1, Arm::Left, GripperAction::Close),
        ],
        fine_tunes: vec![],
        settle: 0.2,
    };
    let mut rng = job_rng(1, &[]);
    let run = execute(&mut world, &script, &cell, &Noise::NONE, &mut NearestPoint, &mut rng).unwrap();
    assert!(run.missed_a_grasp(), "{:?}", run.events);
    assert!(world.held(Arm::Right).contains(&0));
    assert!(world.positions()[0].z > p.z + 0.25, "the held corner went up with the gripper");
    assert!(run.coverage_before.unwrap().ratio > run.coverage_after.unwrap().ratio);
}

#[test]
fn the_scripted_towel_flattening_flattens() {
    let cell = Workcell::default_lab();
    let (_, report) = drape_sim::flatten::flatten_towel(4, 1, &cell, &SceneOptions::default()).unwrap();
    println!("towel 4 seed 1: coverage {:.3} -> {:.3}", report.coverage_before.ratio, report.coverage_after.ratio);
    assert!(!report.execution.missed_a_grasp(), "{:?}", report.execution.events);
    assert!(report.coverage_after.ratio > report.coverage_before.ratio);
    assert!(report.coverage_after.ratio > 0.5);
}
