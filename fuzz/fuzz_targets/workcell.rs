//! The workcell loader: any text is a workcell or an error, never a panic, and a workcell that
//! loads is usable: a robot and a collision model are built for it and its cameras project
//! and back-project finite points.
#![no_main]

use std::path::Path;

use drape_robot::nalgebra::Point3;
use drape_robot::{Robot, Workcell};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let Ok(cell) = Workcell::from_ron(text, Path::new("fuzz-workcell.ron")) else { return };
    let Ok(robot) = Robot::for_workcell(&cell, None) else { return };
    let target = drape_compiler::Target::new(robot, cell, None);
    for cam in &target.workcell.cameras {
        let p = Point3::from(cam.target);
        if let Some((u, v, z)) = cam.project(&p) {
            assert!(u.is_finite() && v.is_finite() && z.is_finite(), "{cam:?}");
            let back = cam.unproject(u, v, z);
            assert!(back.coords.iter().all(|x| x.is_finite()), "{cam:?}");
        }
    }
});
