//! Pictures of a run seen from above, so that a strategy author sees where it goes wrong: the table
//! (outline), the floor around it, the cloth coloured by where it is, both grippers, a label and the
//! coverage (thesis Eq. 7.2) of each moment; numbered PNG frames, a contact sheet of thumbnails and
//! an animated GIF.
//!
//! The picture is oriented like [`crate::coverage::TopView::to_png`]: the robot at the bottom, base
//! +x up, base +y to the left. Colours:
//!
//! * cloth lying on the table (what coverage counts): blue, darker the higher the layer lies
//!   (up to 5 cm);
//! * cloth above the table but higher than [`crate::coverage::ON_TABLE_BAND`] (held, falling):
//!   light orange;
//! * cloth off the table (more than [`crate::physics::BELOW_TABLE`] under its top: over an edge, or
//!   on the floor): red;
//! * the left gripper green, the right one magenta: a filled disc when closed, a ring when open.

use std::path::{Path, PathBuf};

use drape_core::Arm;
use drape_robot::Table;
use image::{Rgb, RgbImage, imageops};

use crate::SimError;
use crate::coverage::ON_TABLE_BAND;
use crate::physics::{BELOW_TABLE, World};

/// Pixel size of a frame, metres.
pub const FRAME_PIXEL: f64 = 0.004;

/// How far beyond the table a frame shows: towards the robot (where the garment hangs during a
/// slide), at the far edge and at the sides, metres.
const MARGIN_NEAR: f64 = 0.35;
const MARGIN: f64 = 0.10;

/// Height of the label strip under each frame, pixels (two lines of 8-pixel text).
const STRIP: u32 = 22;

const FLOOR: Rgb<u8> = Rgb([88, 88, 92]);
const TABLE: Rgb<u8> = Rgb([238, 236, 230]);
const OUTLINE: Rgb<u8> = Rgb([40, 40, 40]);
const HELD: Rgb<u8> = Rgb([250, 190, 120]);
const OFF: Rgb<u8> = Rgb([215, 40, 40]);
const LEFT: Rgb<u8> = Rgb([30, 170, 60]);
const RIGHT: Rgb<u8> = Rgb([200, 40, 200]);
const TEXT: Rgb<u8> = Rgb([20, 20, 20]);
const PAPER: Rgb<u8> = Rgb([255, 255, 255]);

/// One moment of a run.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// What had just happened (`crumpled`, `start`, `3 grasp left at ...`, `settled`).
    pub label: String,
    /// Coverage of the table at that moment, 0..=1.
    pub coverage: f64,
    /// Simulated time, seconds.
    pub time: f64,
    /// The picture, label strip included.
    pub image: RgbImage,
}

/// A gripper to draw: where it is (base x, y) and whether it is closed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GripperMark {
    /// Which arm.
    pub arm: Arm,
    /// Base-frame x, y of the gripper point, metres.
    pub xy: [f64; 2],
    /// Whether the fingers are closed.
    pub closed: bool,
}

/// The frame of `world` now, labelled.
pub fn snapshot(world: &World, label: &str) -> Option<Frame> {
    let table = world.table()?;
    // A gripper the scene never placed (still at the origin, e.g. the free arm before the plan's
    // start) is not drawn.
    let grippers: Vec<GripperMark> = Arm::BOTH
        .iter()
        .filter(|&&arm| world.gripper_pose(arm).translation.vector.norm() > 1e-9)
        .map(|&arm| {
            let t = world.gripper_pose(arm).translation.vector;
            GripperMark { arm, xy: [t.x, t.y], closed: world.is_closed(arm) }
        })
        .collect();
    let coverage = world.coverage().map_or(0.0, |c| c.ratio);
    let image = picture(&world.positions_f64(), world.triangles(), table, &grippers, label, coverage);
    Some(Frame { label: label.to_string(), coverage, time: world.time(), image })
}

/// The frame of a garment at `positions` (for a state no longer in a world, e.g. the crumpled
/// garment before the lift), no grippers drawn.
pub fn snapshot_of(
    positions: &[[f64; 3]],
    triangles: &[[u32; 3]],
    table: &Table,
    coverage: f64,
    time: f64,
    label: &str,
) -> Frame {
    let image = picture(positions, triangles, table, &[], label, coverage);
    Frame { label: label.to_string(), coverage, time, image }
}

/// Renders the picture (see the module docs), with `label` and the coverage in the strip under it.
pub fn picture(
    positions: &[[f64; 3]],
    triangles: &[[u32; 3]],
    table: &Table,
    grippers: &[GripperMark],
    label: &str,
    coverage: f64,
) -> RgbImage {
    let px = FRAME_PIXEL;
    let (x0, x1) = (table.near_edge_x() - MARGIN_NEAR, table.far_edge_x() + MARGIN);
    let (y0, y1) =
        (table.top_center[1] - table.size[1] / 2.0 - MARGIN, table.top_center[1] + table.size[1] / 2.0 + MARGIN);
    let w = ((y1 - y0) / px).ceil() as u32;
    let h = ((x1 - x0) / px).ceil() as u32;
    // Base (x, y) -> pixel (column, row): robot at the bottom, +y to the left.
    let to_px = |x: f64, y: f64| ((y1 - y) / px, (x1 - x) / px);
    let mut img = RgbImage::from_pixel(w, h + STRIP, PAPER);
    for r in 0..h {
        for c in 0..w {
            let (x, y) = (x1 - (r as f64 + 0.5) * px, y1 - (c as f64 + 0.5) * px);
            let on = table.contains_xy(x, y);
            img.put_pixel(c, r, if on { TABLE } else { FLOOR });
        }
    }
    // The table's outline.
    let (c0, r0) = to_px(table.far_edge_x(), table.top_center[1] + table.size[1] / 2.0);
    let (c1, r1) = to_px(table.near_edge_x(), table.top_center[1] - table.size[1] / 2.0);
    let clamp = |v: f64, hi: u32| (v.round().max(0.0) as u32).min(hi - 1);
    let (c0, c1, r0, r1) = (clamp(c0, w), clamp(c1, w), clamp(r0, h), clamp(r1, h));
    for c in c0..=c1 {
        img.put_pixel(c, r0, OUTLINE);
        img.put_pixel(c, r1, OUTLINE);
    }
    for r in r0..=r1 {
        img.put_pixel(c0, r, OUTLINE);
        img.put_pixel(c1, r, OUTLINE);
    }
    // Cloth: the highest surface in each pixel (a z-buffer over the triangles).
    let top = table.top_z();
    let mut zbuf = vec![f64::MIN; (w * h) as usize];
    for t in triangles {
        let p = t.map(|i| positions[i as usize]);
        let z = p.iter().map(|q| q[2]).fold(f64::MIN, f64::max);
        let centre = [(p[0][0] + p[1][0] + p[2][0]) / 3.0, (p[0][1] + p[1][1] + p[2][1]) / 3.0];
        let colour = if z > top + ON_TABLE_BAND {
            HELD
        } else if z < top - BELOW_TABLE || !table.contains_xy(centre[0], centre[1]) {
            OFF
        } else {
            let shade = ((z - top).max(0.0) / 0.05).min(1.0);
            Rgb([(110.0 - 80.0 * shade) as u8, (150.0 - 90.0 * shade) as u8, (235.0 - 90.0 * shade) as u8])
        };
        let q = p.map(|v| to_px(v[0], v[1]));
        fill_triangle(q, w, h, |k| {
            if z > zbuf[k] {
                zbuf[k] = z;
                img.put_pixel(k as u32 % w, k as u32 / w, colour);
            }
        });
    }
    for g in grippers {
        let (c, r) = to_px(g.xy[0], g.xy[1]);
        let colour = if g.arm == Arm::Left { LEFT } else { RIGHT };
        disc(&mut img, c, r, 7.0, if g.closed { 0.0 } else { 4.5 }, colour, h);
    }
    let text = format!("{:.1}%  {label}", 100.0 * coverage);
    let per_line = ((w - 4) / 8) as usize;
    let first: String = text.chars().take(per_line).collect();
    let second: String = text.chars().skip(per_line).take(per_line).collect();
    draw_text(&mut img, 2, h + 2, &first, w - 2, TEXT);
    draw_text(&mut img, 2, h + 12, &second, w - 2, TEXT);
    img
}

fn fill_triangle(q: [(f64, f64); 3], w: u32, h: u32, mut f: impl FnMut(usize)) {
    let [a, b, c] = q;
    let area = (b.0 - a.0) * (c.1 - a.1) - (b.1 - a.1) * (c.0 - a.0);
    if area.abs() < 1e-12 || !area.is_finite() {
        return;
    }
    let lo_x = a.0.min(b.0).min(c.0).floor().max(0.0) as i64;
    let hi_x = (a.0.max(b.0).max(c.0).ceil() as i64).min(w as i64 - 1);
    let lo_y = a.1.min(b.1).min(c.1).floor().max(0.0) as i64;
    let hi_y = (a.1.max(b.1).max(c.1).ceil() as i64).min(h as i64 - 1);
    let edge = |p: (f64, f64), q: (f64, f64), x: f64, y: f64| (q.0 - p.0) * (y - p.1) - (q.1 - p.1) * (x - p.0);
    let s = area.signum();
    for y in lo_y..=hi_y {
        for x in lo_x..=hi_x {
            let (fx, fy) = (x as f64 + 0.5, y as f64 + 0.5);
            if s * edge(a, b, fx, fy) >= 0.0 && s * edge(b, c, fx, fy) >= 0.0 && s * edge(c, a, fx, fy) >= 0.0 {
                f((x + w as i64 * y) as usize);
            }
        }
    }
}

/// A disc (`inner` = 0) or ring of radius `outer` pixels, clipped to the picture's top `h` rows.
fn disc(img: &mut RgbImage, c: f64, r: f64, outer: f64, inner: f64, colour: Rgb<u8>, h: u32) {
    let (w, _) = img.dimensions();
    let c = c.clamp(0.0, w as f64 - 1.0);
    let r = r.clamp(0.0, h as f64 - 1.0);
    for y in (r - outer).floor().max(0.0) as u32..=((r + outer).ceil() as u32).min(h - 1) {
        for x in (c - outer).floor().max(0.0) as u32..=((c + outer).ceil() as u32).min(w - 1) {
            let d = ((x as f64 + 0.5 - c).powi(2) + (y as f64 + 0.5 - r).powi(2)).sqrt();
            if d <= outer && d >= inner {
                img.put_pixel(x, y, colour);
            } else if d <= outer + 1.0 && d > outer {
                img.put_pixel(x, y, OUTLINE);
            }
        }
    }
}

/// Draws `text` in the 8x8 public-domain bitmap font from (x, y), cut at `max_x`.
fn draw_text(img: &mut RgbImage, x: u32, y: u32, text: &str, max_x: u32, colour: Rgb<u8>) {
    let (w, h) = img.dimensions();
    for (k, ch) in text.chars().enumerate() {
        let left = x + 8 * k as u32;
        if left + 8 > max_x.min(w) {
            break;
        }
        let code = if ch.is_ascii() { ch as usize } else { b'?' as usize };
        let glyph = font8x8::legacy::BASIC_LEGACY[code];
        for (row, bits) in glyph.iter().enumerate() {
            for col in 0..8 {
                if bits & (1 << col) != 0 && y + (row as u32) < h {
                    img.put_pixel(left + col, y + row as u32, colour);
                }
            }
        }
    }
}

/// A grid of thumbnails (half size), each with its label (two lines) and coverage under it.
pub fn contact_sheet(frames: &[Frame], columns: u32) -> Option<RgbImage> {
    let first = frames.first()?;
    let (fw, fh) = first.image.dimensions();
    let (tw, th) = (fw / 2, (fh - STRIP) / 2);
    let cap = 2 * 10 + 2;
    let columns = columns.clamp(1, frames.len() as u32);
    let rows = (frames.len() as u32).div_ceil(columns);
    let (cell_w, cell_h) = (tw + 6, th + cap + 6);
    let mut sheet = RgbImage::from_pixel(columns * cell_w + 6, rows * cell_h + 6, PAPER);
    for (k, f) in frames.iter().enumerate() {
        let (col, row) = (k as u32 % columns, k as u32 / columns);
        let (x, y) = (6 + col * cell_w, 6 + row * cell_h);
        let body = imageops::crop_imm(&f.image, 0, 0, fw, fh - STRIP).to_image();
        let thumb = imageops::resize(&body, tw, th, imageops::FilterType::Triangle);
        imageops::replace(&mut sheet, &thumb, x as i64, y as i64);
        let per_line = (tw / 8) as usize;
        let head = format!("{k:02} {:.1}%", 100.0 * f.coverage);
        let label: String = f.label.chars().take(per_line).collect();
        draw_text(&mut sheet, x, y + th + 2, &head, x + tw, TEXT);
        draw_text(&mut sheet, x, y + th + 12, &label, x + tw, TEXT);
    }
    Some(sheet)
}

/// What [`write_frames`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct Written {
    /// The numbered frames, in order.
    pub frames: Vec<PathBuf>,
    /// The contact sheet.
    pub sheet: Option<PathBuf>,
    /// The animated GIF.
    pub gif: Option<PathBuf>,
}

fn file_name(k: usize, label: &str) -> String {
    let mut slug: String = label
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c.to_ascii_lowercase() } else { '-' })
        .collect::<String>()
        .split('-')
        .filter(|s| !s.is_empty())
        .collect::<Vec<_>>()
        .join("-");
    slug.truncate(40);
    format!("{k:03}-{}.png", slug.trim_end_matches('-'))
}

/// Writes `frames` into `dir` (created if needed): `000-<label>.png`, ..., `contact-sheet.png` and
/// `run.gif` (one frame a second).
pub fn write_frames(dir: &Path, frames: &[Frame]) -> Result<Written, SimError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| SimError::Io { path, source }
    };
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let mut written = Written { frames: Vec::new(), sheet: None, gif: None };
    for (k, f) in frames.iter().enumerate() {
        let path = dir.join(file_name(k, &f.label));
        let png = crate::coverage::encode_png(&f.image)?;
        drape_core::write_atomic(&path, &png).map_err(io(&path))?;
        written.frames.push(path);
    }
    if let Some(sheet) = contact_sheet(frames, 4) {
        let path = dir.join("contact-sheet.png");
        let png = crate::coverage::encode_png(&sheet)?;
        drape_core::write_atomic(&path, &png).map_err(io(&path))?;
        written.sheet = Some(path);
    }
    if !frames.is_empty() {
        let path = dir.join("run.gif");
        let gif = encode_gif(frames)?;
        drape_core::write_atomic(&path, &gif).map_err(io(&path))?;
        written.gif = Some(path);
    }
    Ok(written)
}

/// The frames as an animated GIF, one second each, looping.
pub fn encode_gif(frames: &[Frame]) -> Result<Vec<u8>, SimError> {
    use image::codecs::gif::{GifEncoder, Repeat};
    use image::{Delay, DynamicImage, Frame as GifFrame};
    let err = |e: image::ImageError| SimError::Image { path: "run.gif".into(), message: e.to_string() };
    let mut bytes = Vec::new();
    {
        let mut enc = GifEncoder::new_with_speed(&mut bytes, 20);
        enc.set_repeat(Repeat::Infinite).map_err(err)?;
        for f in frames {
            let rgba = DynamicImage::ImageRgb8(f.image.clone()).to_rgba8();
            enc.encode_frame(GifFrame::from_parts(rgba, 0, 0, Delay::from_numer_denom_ms(1000, 1))).map_err(err)?;
        }
    }
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frame_shows_the_table_the_cloth_and_the_grippers() {
        let table = drape_robot::Workcell::default_lab().table;
        let z = table.top_z() + 0.005;
        let on = [[0.5, -0.1, z], [0.7, -0.1, z], [0.5, 0.1, z], [0.7, 0.1, z]];
        let tris = [[0u32, 1, 2], [1, 3, 2]];
        let g = [
            GripperMark { arm: Arm::Left, xy: [0.3, 0.3], closed: true },
            GripperMark { arm: Arm::Right, xy: [0.3, -0.3], closed: false },
        ];
        let img = picture(&on, &tris, &table, &g, "1 grasp left", 0.5);
        let (w, h) = img.dimensions();
        assert_eq!(w, ((table.size[1] + 2.0 * MARGIN) / FRAME_PIXEL).ceil() as u32);
        assert_eq!(h, ((table.size[0] + MARGIN + MARGIN_NEAR) / FRAME_PIXEL).ceil() as u32 + STRIP);
        let count = |c: Rgb<u8>| img.pixels().filter(|p| **p == c).count();
        assert!(count(LEFT) > 100, "the closed left gripper is a disc");
        assert!(count(RIGHT) > 20 && count(RIGHT) < count(LEFT), "the open right gripper is a ring");
        assert!(count(FLOOR) > 1000 && count(TABLE) > 1000);
        let blue = img.pixels().filter(|p| p[2] > 150 && p[0] < 130).count() as f64;
        let expected = 0.2 * 0.2 / (FRAME_PIXEL * FRAME_PIXEL);
        assert!((blue / expected - 1.0).abs() < 0.1, "{blue} cloth pixels, expected {expected}");
        assert!(img.pixels().skip((w * (h - STRIP)) as usize).any(|p| *p == TEXT), "a label");
        // Cloth off the table edge is red.
        let x0 = table.near_edge_x();
        let off = [[x0 - 0.2, 0.0, z - 0.2], [x0 - 0.1, 0.0, z - 0.2], [x0 - 0.2, 0.1, z - 0.2]];
        let img = picture(&off, &[[0, 1, 2]], &table, &[], "off", 0.0);
        assert!(img.pixels().any(|p| *p == OFF));
    }

    #[test]
    fn frames_write_numbered_pngs_a_contact_sheet_and_a_gif() {
        let table = drape_robot::Workcell::default_lab().table;
        let z = table.top_z() + 0.005;
        let pts = [[0.5, -0.1, z], [0.7, -0.1, z], [0.5, 0.1, z]];
        let frames: Vec<Frame> = ["crumpled", "0 grasp left at right + (10 cm, 0, -45 cm)", "settled"]
            .iter()
            .enumerate()
            .map(|(k, l)| snapshot_of(&pts, &[[0, 1, 2]], &table, 0.1 * k as f64, k as f64, l))
            .collect();
        let dir = tempfile::tempdir().unwrap();
        let w = write_frames(dir.path(), &frames).unwrap();
        assert_eq!(w.frames.len(), 3);
        assert!(w.frames[1].ends_with("001-0-grasp-left-at-right-10-cm-0-45-cm.png"), "{:?}", w.frames[1]);
        let sheet = image::open(w.sheet.unwrap()).unwrap();
        let (fw, fh) = frames[0].image.dimensions();
        assert!(sheet.width() > 3 * fw / 2 && sheet.height() > (fh - STRIP) / 2, "3 thumbnails in a row");
        let gif = std::fs::read(w.gif.unwrap()).unwrap();
        assert_eq!(&gif[..6], b"GIF89a");
    }
}
