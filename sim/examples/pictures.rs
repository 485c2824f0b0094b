//! Renders the pictures under `docs/sim/`:
//! `cargo run --release -p drape-sim --example pictures -- docs/sim`.
//!
//! * `hanging-<shape>.png`: the configuration camera's depth image (Xtion noise, segmented like the
//!   thesis's images) of instance 2 hanging in configuration 1, near = white, far = grey.
//! * `segments-<shape>.png`: the ten grasp segments on the flat garment, grasp points in black.
//! * `flattened-towel.png`: the table from above after the scripted towel flattening (robot at the
//!   bottom), and `crumpled-towel.png` before it.

use std::path::Path;

use drape_core::{Configuration, Shape};
use drape_robot::{CameraRole, Workcell};
use drape_sim::camera::{self, Noise, RenderScene};
use drape_sim::coverage::TopView;
use drape_sim::*;
use image::{ImageBuffer, Luma};

fn segment_map(shape: Shape, out: &Path) -> Result<(), Box<dyn std::error::Error>> {
    let g = GarmentSpec::get(shape, 2)?.build()?;
    let seg = Segments::of(&g);
    let [w, h] = g.flat_size();
    let px = 0.005;
    let (nx, ny) = ((w / px).ceil() as u32 + 1, (h / px).ceil() as u32 + 1);
    let mut img: ImageBuffer<Luma<u8>, Vec<u8>> = ImageBuffer::from_pixel(nx, ny, Luma([255]));
    let flat = g.flat();
    // Paint each front triangle with its segment's shade (the segment of its first vertex).
    let owner: std::collections::HashMap<u32, usize> =
        seg.segments.iter().enumerate().flat_map(|(k, s)| s.vertices.iter().map(move |&v| (v, k))).collect();
    for t in g.mesh().triangles() {
        let Some(&k) = t.iter().find_map(|v| owner.get(v)) else { continue };
        let shade = 90 + (k as u8 % 2) * 60 + (k as u8 / 2) * 15;
        let p = t.map(|i| flat[i as usize]);
        let (x0, x1) =
            (p.iter().map(|q| q[0]).fold(f64::MAX, f64::min), p.iter().map(|q| q[0]).fold(f64::MIN, f64::max));
        let (y0, y1) =
            (p.iter().map(|q| q[1]).fold(f64::MAX, f64::min), p.iter().map(|q| q[1]).fold(f64::MIN, f64::max));
        let area = (p[1][0] - p[0][0]) * (p[2][1] - p[0][1]) - (p[1][1] - p[0][1]) * (p[2][0] - p[0][0]);
        for iy in (y0 / px).floor() as u32..=((y1 / px).ceil() as u32).min(ny - 1) {
            for ix in (x0 / px).floor() as u32..=((x1 / px).ceil() as u32).min(nx - 1) {
                let (x, y) = (ix as f64 * px, iy as f64 * px);
                let e = |a: [f64; 2], b: [f64; 2]| (b[0] - a[0]) * (y - a[1]) - (b[1] - a[1]) * (x - a[0]);
                let s = area.signum();
                if s * e(p[0], p[1]) >= 0.0 && s * e(p[1], p[2]) >= 0.0 && s * e(p[2], p[0]) >= 0.0 {
                    img.put_pixel(ix, ny - 1 - iy, Luma([shade]));
                }
            }
        }
    }
    for s in &seg.segments {
        let (cx, cy) = ((s.centre[0] / px) as i64, (s.centre[1] / px) as i64);
        for dy in -3..=3 {
            for dx in -3..=3 {
                let (x, y) = (cx + dx, ny as i64 - 1 - (cy + dy));
                if x >= 0 && y >= 0 && (x as u32) < nx && (y as u32) < ny {
                    img.put_pixel(x as u32, y as u32, Luma([0]));
                }
            }
        }
    }
    img.save(out.join(format!("segments-{shape}.png")))?;
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::path::PathBuf::from(std::env::args().nth(1).unwrap_or_else(|| "docs/sim".into()));
    std::fs::create_dir_all(&out)?;
    let cell = Workcell::default_lab();
    let cam = cell.camera(CameraRole::Configuration).ok_or("no configuration camera")?;
    for shape in Shape::ALL {
        segment_map(shape, &out)?;
        let spec = GarmentSpec::get(shape, 2)?;
        let (world, h) = hang(&spec, Configuration::new(1).unwrap(), 1, &cell, &SceneOptions::default())?;
        let img = camera::render(&RenderScene::of_world(&world), cam, &Noise::XTION, &mut seeded_rng(1));
        std::fs::write(out.join(format!("hanging-{shape}.png")), img.segmented().preview_png(1.0, 1.8)?)?;
        let rows: Vec<u32> =
            (0..img.height).filter(|v| (0..img.width).any(|u| img.mask[(u + v * img.width) as usize] > 0)).collect();
        let cols: Vec<u32> =
            (0..img.width).filter(|u| (0..img.height).any(|v| img.mask[(u + v * img.width) as usize] > 0)).collect();
        println!(
            "{shape}: {} garment pixels, rows {:?}..{:?}, columns {:?}..{:?}, settled {}, held at z {:.2}, lowest z {:.2}",
            img.garment_pixels(),
            rows.first(),
            rows.last(),
            cols.first(),
            cols.last(),
            h.settled,
            h.grasp[2],
            h.lowest_point[2]
        );
    }
    // The crumpled start of the flattening below (the same random stream as `flatten_towel`).
    let towel = std::sync::Arc::new(GarmentSpec::get(Shape::Towel, 1)?.build()?);
    let mut rng = scene::job_rng(1, &[Shape::Towel.index() as u64, 1, 0xF1A7]);
    Segments::of(&towel).grasp_vertex(
        &towel,
        Configuration::new(1).unwrap(),
        SceneOptions::default().jitter,
        &mut rng,
    )?;
    let crumpled = scene::drop_crumpled(towel, &cell, &SceneOptions::default(), &mut rng)?;
    let view = TopView::render(&crumpled.positions_f64(), crumpled.triangles(), &cell.table, 0.0025);
    std::fs::write(out.join("crumpled-towel.png"), view.to_png()?)?;
    let (world, report) = flatten::flatten_towel(1, 1, &cell, &SceneOptions::default())?;
    let view = TopView::render(&world.positions_f64(), world.triangles(), &cell.table, 0.0025);
    std::fs::write(out.join("flattened-towel.png"), view.to_png()?)?;
    println!("flattened towel: coverage {:.3} -> {:.3}", report.coverage_before.ratio, report.coverage_after.ratio);
    Ok(())
}
