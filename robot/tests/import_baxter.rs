//! The committed `robot/baxter.ron` is what `drape robot import-urdf` makes of Baxter's URDF, number for number.

// The URDF's own literals (1.57079632679, 0.7854) are what must survive, not the exact constants.
#![allow(clippy::approx_constant)]

mod common;

use std::path::Path;

use drape_robot::urdf::{ImportOptions, import_file};
use drape_robot::{BAXTER_RON, RobotDescription};

#[test]
fn committed_description_matches_a_fresh_import() {
    let Some(shared) = common::shared_dir() else { return };
    let urdf = shared.join("baxter/baxter_description/urdf/baxter_base/baxter_base.urdf.xacro");
    let imported = import_file(&urdf, &ImportOptions::baxter()).expect("Baxter's URDF imports");
    let committed = RobotDescription::from_ron(BAXTER_RON, Path::new("robot/baxter.ron")).unwrap();
    let fresh = &imported.description;
    // Field by field first, so that a difference says where it is.
    assert_eq!(fresh.tool_offset, committed.tool_offset);
    for (a, b) in fresh.arms.iter().zip(&committed.arms) {
        for (la, lb) in a.links.iter().zip(&b.links) {
            assert_eq!(la, lb, "{} arm, link `{}` differs from the committed file", a.side, la.name);
        }
        assert_eq!(a, b);
    }
    assert_eq!(fresh.bodies, committed.bodies, "fixed bodies differ");
    assert_eq!(fresh.disabled_collisions, committed.disabled_collisions, "disabled pairs differ");
    assert_eq!(fresh, &committed);
    assert_eq!(fresh.to_ron(), BAXTER_RON, "same numbers, but the text differs: re-run import-urdf");
}

#[test]
fn import_keeps_the_urdf_numbers() {
    let Some(_) = common::shared_dir() else { return };
    let d = RobotDescription::from_ron(BAXTER_RON, Path::new("robot/baxter.ron")).unwrap();
    let left = d.arm(drape_robot::Arm::Left).unwrap();
    let mount = &left.links.iter().find(|l| l.name == "left_arm_mount").unwrap().joint;
    assert_eq!(mount.origin.xyz, [0.024645, 0.219645, 0.118588]);
    assert_eq!(mount.origin.rpy, [0.0, 0.0, 0.7854]);
    let w1 = left.revolute_joints().find(|(j, _, _)| j.name == "left_w1").unwrap();
    assert_eq!(w1.0.origin.rpy, [-1.57079632679, -1.57079632679, 0.0]);
    assert_eq!((w1.2.lower, w1.2.upper, w1.2.velocity, w1.2.effort), (-1.57079632679, 2.094, 4.0, 15.0));
}
