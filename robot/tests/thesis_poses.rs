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
/// Poses reached, failures as text, both arms' joints per fully reached row.
type Solved = (usize, Vec<String>, Vec<Option<[[f64; 7]; 2]>>);

fn solve_all(robot: &Robot, rows: &[Row]) -> Solved {
    let opts = IkOptions { max_restarts: 1000, ..IkOptions::default() };
    let mut reached = 0;
    let mut failures = Vec::new();
    let mut sols = Vec::new();
    for row in rows {
        let mut qs = [[0.0; 7]; 2];
        let mut ok = true;
        for (arm, target, _) in &row.poses {
            let chain = robot.arm(*arm);
            match chain.solve_ik(&IkTarget::full(*target), &chain.mid_range(), &opts) {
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
    let (reached, failures, _) = solve_all(&robot, &rows);
    println!("tool offset {} m: {reached}/{total} reachable", robot.tool_offset());
    for f in &failures {
        println!("  unreachable: {f}");
    }
    // Both arms of a row together, collision-free against each other, the body and the table.
    let model = CollisionModel::with_workcell(&robot, &Workcell::default_lab());
    let opts = IkOptions::default();
    let mut free_rows = 0;
    for row in &rows {
        let [(_, right_t, _), (_, left_t, _)] = &row.poses;
        let (left, right) = (robot.arm(Arm::Left), robot.arm(Arm::Right));
        let mut result = None;
        let mut why = String::from("out of reach");
        for t in 0..20u64 {
            let o = IkOptions { rng_seed: t, ..opts };
            let qr = match model.solve_ik_collision_free(
                Arm::Right,
                &IkTarget::full(*right_t),
                &right.mid_range(),
                &left.mid_range(),
                &o,
                5,
            ) {
                Ok(q) => q,
                Err(e) => {
                    why = format!("right: {e}");
                    continue;
                }
            };
            match model.solve_ik_collision_free(
                Arm::Left,
                &IkTarget::full(*left_t),
                &left.mid_range(),
                &qr.joints,
                &o,
                10,
            ) {
                Ok(ql) => {
                    result = Some((ql.joints, qr.joints));
                    break;
                }
                Err(e) => why = format!("left: {e}"),
            }
        }
        match result {
            Some((ql, qr)) => {
                assert!(model.colliding_pairs(&ql, &qr).is_empty());
                free_rows += 1;
            }
            None => println!("  {} step {}: no collision-free pair of solutions: {why}", row.file, row.step),
        }
    }
    println!("{free_rows}/{} rows have collision-free solutions for both arms", rows.len());
    // The model must agree with the robot that ran these poses: a wrong chain, offset or limit shows up as many
    // misses or large residuals. The misses that remain are near the edge of the workspace (under 2 cm).
    assert!(reached + 2 >= total, "only {reached}/{total} reachable: {failures:?}");
    for f in &failures {
        let metres: f64 = f.split(": ").nth(1).unwrap().split(' ').next().unwrap().parse().unwrap();
        assert!(metres < 0.02, "{f}");
    }
    // Measured: 32 of 36. Besides the two rows out of reach, tshirt/designing_stage_2 steps 1-2 bring the left
    // forearm down onto the default workcell's table near its near edge (x = 0.25 m).
    assert!(free_rows + 4 >= rows.len(), "{free_rows}/{} rows collision-free", rows.len());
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
    for offset in [0.0, 0.04, 0.08, 0.12, 0.1577, 0.20, 0.25] {
        let robot = Robot::baxter().with_tool_offset(offset).unwrap();
        let (reached, failures, _) = solve_all(&robot, &rows);
        println!("tool offset {offset:.4} m: {reached}/{} reachable", rows.len() * 2);
        for f in failures.iter().take(5) {
            println!("  unreachable: {f}");
        }
        reach.push(reached);
    }
    // Reachability pins the offset only loosely (it is flat from the bare hand to 0.1577 m), but a 0.25 m tool is
    // clearly wrong: many poses fall out of reach.
    assert!(reach[4] > reach[6] + 5, "{reach:?}");
    // The table: the authors grasp on it at z = -0.22 with the gripper frame between the fingertips; with the
    // bare hand as their frame (offset 0), the fingers would reach 0.16 m below that, far into the table.
    let grasp_z = -0.22;
    assert!(grasp_z - 0.005 > cell.table.top_z(), "fingertips with 0.1577 m above the table");
    assert!(grasp_z - 0.16285 < cell.table.top_z() - 0.1, "bare-hand frame would put the fingers in the table");
}
