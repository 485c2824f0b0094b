//! What the library's lay-down reaches when the grippers hold exactly the points it should: drops a
//! catalogue garment, hangs it from one flat point (right gripper), closes the left gripper on a
//! second flat point where it hangs (ground truth, no camera, no arm), then runs the lay-down of
//! `strategies/common.drape` (edge across the table at 90% of the points' flat distance, the
//! 45-degree drag onto the table, both grippers open in one step) and prints the coverage (thesis
//! Eq. 7.2). An upper bound for strategies that find those points by perception.
//!
//! `cargo run --release --example ideal_laydown -- SHAPE PAIR [instances=1,2,3,4] [seeds=1,2]`,
//! PAIR one of `long-edge`, `short-edge`, `diagonal` (towel), `hem-corners`, `shoulders`, `side-seam` (tops), `waist-corners`,
//! `leg-hems` (jeans). Instead of catalogue instances, `random:FIRST:N` takes N garments drawn from
//! seeds FIRST.. (`GarmentSpec::random`), each dropped once (its seed is the drop's). With
//! `FRACTION=F` the edge is held at F of the points' flat distance (default 0.9, about where
//! `stretch to 100% of span` holds it: a towel edge hangs 86-91% of its length). With `PNG=DIR`,
//! the top view after each run goes to DIR. With `FLING=SPEED` (m/s, mean) a fling replaces the
//! drag: forward by `FLING_X` (0.30 m) and up by `FLING_Z` (0.10 m), then back and down onto the
//! near edge at `FLING_BACK` (1.0) times the speed.

use std::sync::Arc;

use drape_core::{Arm, Shape};
use drape_robot::Workcell;
use drape_robot::nalgebra::{Isometry3, Translation3, Vector3};
use drape_sim::coverage::TopView;
use drape_sim::garment::Dimensions;
use drape_sim::physics::{World, hold_orientation};
use drape_sim::scene::{drop_crumpled, grasp_and_hang, job_rng};
use drape_sim::{GarmentSpec, SceneOptions};

/// The two flat points `[u, v]` (metres from the flat bounding box's lower-left corner) of `pair`.
fn points(spec: &GarmentSpec, size: [f64; 2], pair: &str) -> Option<([f64; 2], [f64; 2])> {
    let [w, h] = size;
    match (spec.dimensions, pair) {
        (Dimensions::Towel { .. }, "long-edge") => {
            Some(if w >= h { ([0.0, 0.0], [w, 0.0]) } else { ([0.0, 0.0], [0.0, h]) })
        }
        (Dimensions::Towel { .. }, "diagonal") => Some(([0.0, 0.0], [w, h])),
        (Dimensions::Towel { .. }, "short-edge") => {
            Some(if w < h { ([0.0, 0.0], [w, 0.0]) } else { ([0.0, 0.0], [0.0, h]) })
        }
        (Dimensions::Top { body_width, body_length, sleeve_width, .. }, _) => {
            let side = (w - body_width) / 2.0;
            match pair {
                "hem-corners" => Some(([side, 0.0], [side + body_width, 0.0])),
                "shoulders" => Some(([side, body_length], [side + body_width, body_length])),
                // One side seam, hem corner to armpit: the garment hangs its width below it.
                "side-seam" => Some(([side, 0.0], [side, body_length - sleeve_width])),
                _ => None,
            }
        }
        (Dimensions::Jeans { .. }, "waist-corners") => Some(([0.0, h], [w, h])),
        (Dimensions::Jeans { leg_width, .. }, "leg-hems") => Some(([leg_width / 2.0, 0.0], [w - leg_width / 2.0, 0.0])),
        _ => None,
    }
}

/// Moves both grippers in straight lines to their targets together, easing in and out.
fn move_both(world: &mut World, to: [[f64; 3]; 2], speed: f64) -> Result<(), Box<dyn std::error::Error>> {
    let from = [world.gripper_pose(Arm::Left), world.gripper_pose(Arm::Right)];
    let dist = (0..2).map(|k| (Vector3::from(to[k]) - from[k].translation.vector).norm()).fold(0.0, f64::max);
    let duration = (dist / speed).max(world.settings().dt());
    world.advance_with(duration, |w, s| {
        let e = s * s * (3.0 - 2.0 * s);
        for (k, arm) in [Arm::Left, Arm::Right].into_iter().enumerate() {
            let p = from[k].translation.vector + (Vector3::from(to[k]) - from[k].translation.vector) * e;
            w.set_gripper_pose(arm, Isometry3::from_parts(Translation3::from(p), from[k].rotation))?;
        }
        Ok(())
    })?;
    Ok(())
}

fn list(arg: Option<&String>, default: &str) -> Vec<u64> {
    arg.map(String::as_str).unwrap_or(default).split(',').map(|x| x.parse().expect("a number")).collect()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (Some(shape), Some(pair)) = (args.first(), args.get(1)) else {
        eprintln!("usage: ideal_laydown SHAPE PAIR [instances=1,2,3,4 | random:FIRST:N] [seeds=1,2]");
        std::process::exit(2);
    };
    let shape: Shape = shape.parse()?;
    let fraction: f64 = std::env::var("FRACTION").map_or(Ok(0.9), |f| f.parse())?;
    // (spec, the key of its drops, the seeds it is dropped with)
    let garments: Vec<(GarmentSpec, u64, Vec<u64>)> = match args.get(2).and_then(|a| a.strip_prefix("random:")) {
        Some(range) => {
            let (first, n) = range.split_once(':').ok_or("random:FIRST:N")?;
            let (first, n): (u64, u64) = (first.parse()?, n.parse()?);
            (first..first + n).map(|g| (GarmentSpec::random(shape, g), 0, vec![g])).collect()
        }
        None => {
            let seeds = list(args.get(3), "1,2");
            let instances = list(args.get(2), "1,2,3,4");
            instances
                .into_iter()
                .map(|i| Ok((GarmentSpec::get(shape, i as u8)?, i, seeds.clone())))
                .collect::<Result<_, drape_sim::SimError>>()?
        }
    };
    let workcell = Workcell::default_lab();
    let opts = SceneOptions::default();
    let top = workcell.table.top_z();
    let near = workcell.table.near_edge_x();
    let mut all = Vec::new();
    for (spec, instance, seeds) in &garments {
        let garment = Arc::new(spec.build()?);
        let Some((a, b)) = points(spec, garment.flat_size(), pair) else {
            eprintln!("no pair `{pair}` on a {shape}");
            std::process::exit(2);
        };
        let (va, vb) = (garment.nearest_front_vertex(a), garment.nearest_front_vertex(b));
        let apart = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
        for &seed in seeds {
            let mut rng = job_rng(seed, &[shape.index() as u64, *instance, 0x1DEA]);
            let garment_ref = if *instance == 0 { format!("random:{seed}") } else { format!("#{instance}") };
            let mut world = drop_crumpled(garment.clone(), &workcell, &opts, &mut rng)?;
            let before = world.coverage().map_or(0.0, |c| c.ratio);
            grasp_and_hang(&mut world, Arm::Right, va, &opts)?;
            let p = world.positions()[vb as usize];
            world.set_gripper_pose(
                Arm::Left,
                Isometry3::from_parts(Translation3::new(p.x as f64, p.y as f64, p.z as f64), hold_orientation()),
            )?;
            let caught = world.close_gripper_on(Arm::Left, vb)?;
            world.advance(world.settings().close_time)?;
            // `lay_down`: the edge across the table at `fraction` of the points' distance (at most
            // 75 cm), centred where the library holds it, then the 45-degree drag over 62 cm and
            // one release.
            let half = (fraction * apart).min(0.75) / 2.0;
            let (y0, x0, z0) = (0.055, 0.65, 0.45);
            move_both(&mut world, [[x0, y0 + half, z0], [x0, y0 - half, z0]], 0.2)?;
            world.advance(2.0)?;
            let end = [near + 0.08, top + 0.03];
            if let Ok(speed) = std::env::var("FLING") {
                // A fling: forward and up fast, then back and down onto the near edge.
                let speed: f64 = speed.parse()?;
                let (fx, fz) = (
                    std::env::var("FLING_X").map_or(Ok(0.30), |f| f.parse())?,
                    std::env::var("FLING_Z").map_or(Ok(0.10), |f| f.parse())?,
                );
                let back: f64 = std::env::var("FLING_BACK").map_or(Ok(1.0), |f| f.parse())?;
                move_both(&mut world, [[x0 + fx, y0 + half, z0 + fz], [x0 + fx, y0 - half, z0 + fz]], speed)?;
                move_both(&mut world, [[end[0], y0 + half, end[1]], [end[0], y0 - half, end[1]]], speed * back)?;
            } else {
                move_both(&mut world, [[x0 + 0.30, y0 + half, z0 - 0.05], [x0 + 0.30, y0 - half, z0 - 0.05]], 0.1)?;
                move_both(&mut world, [[end[0], y0 + half, end[1]], [end[0], y0 - half, end[1]]], 0.1)?;
            }
            world.open_gripper(Arm::Left)?;
            world.open_gripper(Arm::Right)?;
            world.advance(0.5)?;
            move_both(
                &mut world,
                [[end[0] + 0.1, y0 + half, end[1] + 0.1], [end[0] + 0.1, y0 - half, end[1] + 0.1]],
                0.2,
            )?;
            world.advance(1.5)?;
            let after = world.coverage().map_or(0.0, |c| c.ratio);
            if let Some(dir) = std::env::var_os("PNG") {
                let view = TopView::render(&world.positions_f64(), world.triangles(), &workcell.table, 0.005);
                let path = std::path::Path::new(&dir).join(format!("{shape}-{garment_ref}-{seed}-{pair}.png"));
                std::fs::write(path, view.to_png()?)?;
            }
            println!(
                "{shape} {garment_ref} seed {seed} {pair}: caught {caught}, apart {apart:.2} m, coverage {:.1}% -> {:.1}%{}",
                100.0 * before,
                100.0 * after,
                if world.placement().dropped() { " (dropped)" } else { "" }
            );
            all.push(after);
        }
    }
    all.sort_by(f64::total_cmp);
    let flat = all.iter().filter(|c| **c >= 0.9).count();
    println!("{shape} {pair}: {} runs, {flat} at >= 90%, median {:.1}%", all.len(), 100.0 * all[all.len() / 2]);
    Ok(())
}
