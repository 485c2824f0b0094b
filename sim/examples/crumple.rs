//! Measures the crumpled starting states: drops garments drawn at random on the table and prints
//! their coverage (thesis Eq. 7.1) per shape, mean / min / max.
//!
//! `cargo run --release -p drape-sim --example crumple -- [n=12] [seed=1000] [shapes=towel,tshirt]
//! [accordions=2] [squeeze=0.55,0.9] [wavelength=0.1,0.25] [tilt=0.6] [height=0.01] [toss=0.8]
//! [png=DIR]`: `n` random garments per shape from seed `seed` on, each dropped once (drop seed =
//! garment seed); without the crumple settings, the simulator's defaults.

use std::sync::Arc;
use std::time::Instant;

use drape_core::Shape;
use drape_robot::Workcell;
use drape_sim::coverage::TopView;
use drape_sim::scene::{drop_crumpled, job_rng};
use drape_sim::{GarmentSpec, SceneOptions};
use rayon::prelude::*;

fn pair(v: &str) -> [f64; 2] {
    let p: Vec<f64> = v.split(',').map(|x| x.parse().expect("a number")).collect();
    [p[0], *p.get(1).unwrap_or(&p[0])]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut n = 12u64;
    let mut seed = 1000u64;
    let mut shapes: Vec<Shape> = Shape::ALL.to_vec();
    let mut opts = SceneOptions::default();
    let mut crumple: Option<drape_sim::Crumple> = None;
    let mut set = |f: &mut dyn FnMut(&mut drape_sim::Crumple)| {
        let c = crumple.get_or_insert_with(|| drape_sim::Crumple::for_shape(Shape::Tshirt));
        f(c);
    };
    let mut png: Option<std::path::PathBuf> = None;
    for arg in std::env::args().skip(1) {
        let (k, v) = arg.split_once('=').ok_or("arguments are key=value")?;
        match k {
            "n" => n = v.parse()?,
            "seed" => seed = v.parse()?,
            "shapes" => shapes = v.split(',').map(|s| s.parse()).collect::<Result<_, _>>()?,
            "accordions" => set(&mut |c| c.accordions = v.parse().expect("a count")),
            "squeeze" => set(&mut |c| c.squeeze = pair(v)),
            "wavelength" => set(&mut |c| c.wavelength = pair(v)),
            "tilt" => set(&mut |c| c.tilt = v.parse().expect("a number")),
            "height" => set(&mut |c| c.height = v.parse().expect("a number")),
            "toss" => set(&mut |c| c.toss = v.parse().expect("a number")),
            "png" => png = Some(v.into()),
            _ => return Err(format!("unknown setting {k}").into()),
        }
    }
    opts.crumple = crumple;
    if let Some(dir) = &png {
        std::fs::create_dir_all(dir)?;
    }
    let cell = Workcell::default_lab();
    match &opts.crumple {
        Some(c) => println!("{c:?} for every shape"),
        None => println!("the shapes' presets (Crumple::for_shape)"),
    }
    let started = Instant::now();
    let jobs: Vec<(Shape, u64)> = shapes.iter().flat_map(|&s| (seed..seed + n).map(move |k| (s, k))).collect();
    let results: Vec<(Shape, u64, f64, f64)> = jobs
        .par_iter()
        .map(|&(shape, k)| {
            let spec = GarmentSpec::random(shape, k);
            let garment = Arc::new(spec.build().expect("random garments mesh"));
            let mut rng = job_rng(k, &[shape.index() as u64, spec.garment_ref().key(), 0]);
            let world = drop_crumpled(garment, &cell, &opts, &mut rng).expect("the drop runs");
            let c = world.coverage().expect("a table").ratio;
            if let Some(dir) = &png {
                let view = TopView::render(&world.positions_f64(), world.triangles(), &cell.table, 0.005);
                let name = format!("{shape}-{k}-{:02.0}.png", c * 100.0);
                std::fs::write(dir.join(name), view.to_png().expect("png")).expect("writable");
            }
            (shape, k, c, world.placement().below_table)
        })
        .collect();
    for shape in shapes {
        let c: Vec<f64> = results.iter().filter(|r| r.0 == shape).map(|r| r.2).collect();
        let off = results.iter().filter(|r| r.0 == shape && r.3 > 0.0).count();
        let mean = c.iter().sum::<f64>() / c.len() as f64;
        let lo = c.iter().copied().fold(f64::MAX, f64::min);
        let hi = c.iter().copied().fold(f64::MIN, f64::max);
        println!(
            "{shape:<8} n {:>3}  mean {:>5.1}%  min {:>5.1}%  max {:>5.1}%  (partly off the table: {off})",
            c.len(),
            100.0 * mean,
            100.0 * lo,
            100.0 * hi
        );
    }
    println!("{:.1} s wall", started.elapsed().as_secs_f64());
    Ok(())
}
