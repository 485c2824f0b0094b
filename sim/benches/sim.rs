//! `cargo bench -p drape-sim [-- SECTION]`: simulated seconds per wall second for each garment
//! model, the stretch against the solver rate, rendering cost, and the time to generate 100 KCNet
//! images. Sections: `speed`, `stretch`, `render`, `kcnet` (all by default).

use std::sync::Arc;
use std::time::Instant;

use drape_core::{Arm, Configuration, Shape};
use drape_robot::{CameraRole, Workcell};
use drape_sim::camera::{self, Noise, RenderScene};
use drape_sim::dataset::{KcnetOptions, kcnet};
use drape_sim::scene::{self, flat_positions, job_rng};
use drape_sim::{GarmentSpec, SceneOptions, SimSettings, World};
use nalgebra::{Isometry3, Translation3};

fn hanging_world(shape: Shape, settings: SimSettings) -> World {
    let garment = Arc::new(GarmentSpec::get(shape, 2).unwrap().build().unwrap());
    let positions = flat_positions(&garment, [0.55, 0.0, 1.5], 0.0, 0.004);
    let mut world = World::new(garment.clone(), &positions, None, settings).unwrap();
    let [w, h] = garment.flat_size();
    let v = garment.nearest_front_vertex([0.2 * w, 0.9 * h]);
    let p = world.positions()[v as usize];
    world
        .set_gripper_pose(
            Arm::Right,
            Isometry3::from_parts(Translation3::new(p.x, p.y, p.z), drape_sim::physics::hold_orientation()),
        )
        .unwrap();
    world.close_gripper(Arm::Right).unwrap();
    world
}

fn speed() {
    println!("== simulated seconds per wall second (instance 2 of each shape, one thread)");
    println!("{:<8} {:>8} {:>18} {:>18}", "shape", "vertices", "hanging 480Hz/2it", "on table 240Hz/2it");
    let cell = Workcell::default_lab();
    for shape in Shape::ALL {
        let mut world = hanging_world(shape, SimSettings::default());
        world.advance(0.2).unwrap();
        let t = Instant::now();
        world.advance(2.0).unwrap();
        let hanging = 2.0 / t.elapsed().as_secs_f64();
        let garment = world.garment().clone();
        let opts = SceneOptions::default();
        let t = Instant::now();
        let w = scene::drop_crumpled(garment.clone(), &cell, &opts, &mut job_rng(1, &[])).unwrap();
        let table = w.time() / t.elapsed().as_secs_f64();
        println!("{:<8} {:>8} {:>18.3} {:>18.3}", shape.name(), garment.vertex_count(), hanging, table);
    }
}

fn stretch() {
    println!("== edge stretch of a hanging towel against the solver rate (towel 2, 4 s, held by a pinch)");
    println!("{:>8} {:>6} {:>10} {:>10} {:>12}", "rate Hz", "iters", "max", "p99", "sim s/wall s");
    for (rate, it) in [(120.0, 2), (240.0, 2), (240.0, 4), (480.0, 2), (960.0, 2)] {
        let settings = SimSettings { rate_hz: rate, iterations: it, ..SimSettings::default() };
        let mut world = hanging_world(Shape::Towel, settings);
        world.set_extra_damping(2.0);
        let t = Instant::now();
        world.advance(4.0).unwrap();
        let speed = 4.0 / t.elapsed().as_secs_f64();
        println!(
            "{:>8} {:>6} {:>10.3} {:>10.3} {:>12.3}",
            rate,
            it,
            world.measured_stretch(),
            world.stretch_quantile(0.99),
            speed
        );
    }
}

fn render() {
    println!("== rendering a hanging garment with the configuration camera (640x480)");
    let cell = Workcell::default_lab();
    let cam = cell.camera(CameraRole::Configuration).unwrap();
    let spec = GarmentSpec::get(Shape::Shirt, 2).unwrap();
    let (world, _) =
        drape_sim::hang(&spec, Configuration::new(4).unwrap(), 1, &cell, &SceneOptions::default()).unwrap();
    let scene = RenderScene::of_world(&world);
    for (name, noise) in [("no noise", Noise::NONE), ("xtion", Noise::XTION)] {
        let mut rng = drape_sim::seeded_rng(1);
        let t = Instant::now();
        let n = 20;
        let mut img = None;
        for _ in 0..n {
            img = Some(camera::render(&scene, cam, &noise, &mut rng));
        }
        let per = t.elapsed().as_secs_f64() / n as f64 * 1e3;
        let img = img.unwrap();
        let t = Instant::now();
        let png = img.depth_png().unwrap();
        let enc = t.elapsed().as_secs_f64() * 1e3;
        println!(
            "{name:<9} {per:7.2} ms per image, 16-bit PNG {enc:6.2} ms ({} kB), {} garment pixels",
            png.len() / 1024,
            img.garment_pixels()
        );
    }
}

fn kcnet_100() {
    println!("== 100 KCNet images (towel 2, configuration 1: 10 settles x 10 images, all cores)");
    let dir = std::env::temp_dir().join(format!("drape-sim-bench-{}", std::process::id()));
    let cell = Workcell::default_lab();
    let opts = KcnetOptions {
        shapes: vec![Shape::Towel],
        instances: vec![2],
        configurations: vec![Configuration::new(1).unwrap()],
        ..KcnetOptions::default()
    };
    let t = Instant::now();
    let summary = kcnet(&dir, &cell, &opts).unwrap();
    let secs = t.elapsed().as_secs_f64();
    println!(
        "{} images in {secs:.1} s ({:.2} s per image, {} threads); {} settles did not come to rest in time",
        summary.images,
        secs / summary.images as f64,
        rayon::current_num_threads(),
        summary.unsettled
    );
    let _ = std::fs::remove_dir_all(&dir);
}

fn main() {
    let only: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with('-')).collect();
    let run = |name: &str| only.is_empty() || only.iter().any(|o| o == name);
    if run("speed") {
        speed();
    }
    if run("stretch") {
        stretch();
    }
    if run("render") {
        render();
    }
    if run("kcnet") {
        kcnet_100();
    }
}
