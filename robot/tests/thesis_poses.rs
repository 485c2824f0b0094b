//! The thesis authors' executed poses (`../shared/thesis-data/strategies/*/designing_stage_*.csv`, both arms of
//! every row) are reachable on the model, and which tool offset makes them consistent.

mod common;

use std::path::Path;

use drape_robot::nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use drape_robot::{Arm, CollisionModel, IkOptions, IkTarget, Robot, Workcell};

struct Row {
    file: String,
    step: String,
    poses: [(Arm, Isometry3<f64>, f64); 2],
}

fn pose(v: &[f64]) -> (Isometry3<f64>, f64) {
    let q = Quaternion::new(v[6], v[3], v[4], v[5]);
    let n = q.norm();
    (Isometry3::from_parts(Translation3::new(v[0], v[1], v[2]), UnitQuaternion::from_quaternion(q)), n)
}

fn rows(shared: &Path) -> Vec<Row> {
    let mut out = Vec::new();
    for shape in ["towel", "tshirt"] {
        for stage in 1..=5 {
            let path = shared.join(format!("thesis-data/strategies/{shape}/designing_stage_{stage}.csv"));
            let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            for line in text.lines().skip(1).filter(|l| !l.trim().is_empty()) {
                let cells: Vec<&str> = line.split(',').collect();
                let v: Vec<f64> = cells[1..15].iter().map(|c| c.trim().parse().unwrap()).collect();
                let (r, nr) = pose(&v[0..7]);
                let (l, nl) = pose(&v[7..14]);
                out.push(Row {
                    file: format!("{shape}/designing_stage_{stage}"),
                    step: cells[0].to_string(),
                    poses: [(Arm::Right, r, nr), (Arm::Left, l, nl)],
                });
            }
        }
    }
    out
}

/// Solves every pose with `robot`; returns (reached, failures as text, solutions per row).
fn solve_all(robot: &Robot, rows: &[Row]) -> (usize, Vec<String>, Vec<Option<[[f64; 7]; 2]>>) {
    let mut reached = 0;
    let mut failures = Vec::new();
    let mut sols = Vec::new();
    for row in rows {
        let mut qs = [[0.0; 7]; 2];
        let mut ok = true;
        for (arm, target, _) in &row.poses {
            let chain = robot.arm(*arm);
            match chain.solve_ik(&IkTarget::full(*target), &chain.mid_range(), &IkOptions::default()) {
                Ok(s) => {
                    reached += 1;
                    qs[if *arm == Arm::Left { 0 } else { 1 }] = s.joints;
                }
                Err(e) => {
                    ok = false;
                    failures.push(format!(
                        "{} step {} {arm}: {:.4} m, {:.3} deg",
                        row.file,
                        row.step,
                        e.position_error,
                        e.rotation_error.to_degrees()
                    ));
                }
            }
        }
        sols.push(ok.then_some(qs));
    }
    (reached, failures, sols)
}

#[test]
fn the_authors_poses_are_reachable() {
    let Some(shared) = common::shared_dir() else { return };
    let rows = rows(&shared);
    let total = rows.len() * 2;
    let non_unit = rows.iter().flat_map(|r| r.poses.iter()).filter(|p| (p.2 - 1.0).abs() > 1e-6).count();
    println!("{} rows, {total} poses, {non_unit} quaternions not unit length (normalised)", rows.len());
    let robot = Robot::baxter();
    let (reached, failures, sols) = solve_all(&robot, &rows);
    println!("tool offset {} m: {reached}/{total} reachable", robot.tool_offset());
    for f in &failures {
        println!("  unreachable: {f}");
    }
    // Collisions between the two arms' solutions of each row, and with the table.
    let model = CollisionModel::with_workcell(&robot, &Workcell::default_lab());
    let mut colliding = 0;
    for (row, q) in rows.iter().zip(&sols) {
        if let Some([ql, qr]) = q {
            let hits = model.colliding_pairs(ql, qr);
            if !hits.is_empty() {
                colliding += 1;
                println!("  {} step {} collides (first IK solution): {:?}", row.file, row.step, hits);
            }
        }
    }
    println!("{colliding} rows collide at their first IK solution");
    assert_eq!(reached, total, "unreachable: {failures:?}");
}

#[test]
fn which_tool_offset_fits_the_authors_poses() {
    let Some(shared) = common::shared_dir() else { return };
    let rows = rows(&shared);
    let cell = Workcell::default_lab();
    // The lowest gripper target of all rows: where the fingertips would be for each offset.
    let lowest =
        rows.iter().flat_map(|r| r.poses.iter()).map(|p| p.1.translation.vector.z).fold(f64::INFINITY, f64::min);
    println!("lowest target z = {lowest:.4} m; table top at {:.4} m", cell.table.top_z());
    let mut reach = Vec::new();
    for offset in [0.0, 0.12, 0.1577, 0.25] {
        let robot = Robot::baxter().with_tool_offset(offset).unwrap();
        let (reached, failures, _) = solve_all(&robot, &rows);
        println!("tool offset {offset:.4} m: {reached}/{} reachable", rows.len() * 2);
        for f in failures.iter().take(5) {
            println!("  unreachable: {f}");
        }
        reach.push(reached);
    }
    // The authors' frame is the gripper's, not the bare hand's: with 0.1577 m all are reachable.
    assert_eq!(reach[2], rows.len() * 2);
}
