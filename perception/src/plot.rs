//! Pictures of the Garment Similarity Map: points per class and each class's region boundary
//! (the density contour at the region threshold, traced with marching squares), as SVG.

use std::fmt::Write as _;

use crate::gsm::GsmRegions;

/// Class colours (colour-blind friendly, Okabe-Ito), cycled.
const COLOURS: [&str; 8] = ["#0072B2", "#E69F00", "#009E73", "#CC79A7", "#D55E00", "#56B4E9", "#F0E442", "#000000"];

/// What to draw.
#[derive(Debug, Clone, Default)]
pub struct GsmPlot<'a> {
    /// Title above the plot.
    pub title: String,
    /// Points to scatter, each with its (true) class index, in unscaled GSM coordinates.
    pub points: Vec<(usize, [f64; 2])>,
    /// Regions whose boundaries are drawn.
    pub regions: Option<&'a GsmRegions>,
    /// Class labels (the regions' labels are used when there are regions).
    pub labels: Vec<String>,
    /// Grid cells per axis for the contours (default 120).
    pub grid: usize,
}

impl GsmPlot<'_> {
    /// Renders the SVG document.
    pub fn to_svg(&self) -> String {
        let labels: Vec<String> = match self.regions {
            Some(r) => r.classes.iter().map(|c| c.label.clone()).collect(),
            None => self.labels.clone(),
        };
        let scale = self.regions.map(|r| r.rule.scale).unwrap_or(1.0);
        // Bounds: points and region training points, with a margin.
        let mut xs: Vec<f64> = self.points.iter().map(|p| p.1[0]).collect();
        let mut ys: Vec<f64> = self.points.iter().map(|p| p.1[1]).collect();
        if let Some(r) = self.regions {
            for c in &r.classes {
                xs.extend(c.kde.points().iter().map(|p| p[0] / scale));
                ys.extend(c.kde.points().iter().map(|p| p[1] / scale));
            }
        }
        let (mut x0, mut x1) = bounds(&xs);
        let (mut y0, mut y1) = bounds(&ys);
        let (mx, my) = ((x1 - x0) * 0.08, (y1 - y0) * 0.08);
        x0 -= mx;
        x1 += mx;
        y0 -= my;
        y1 += my;
        let (w, h, left, top, pw, ph) = (760.0, 600.0, 60.0, 40.0, 560.0, 520.0);
        let sx = |x: f64| left + (x - x0) / (x1 - x0) * pw;
        let sy = |y: f64| top + ph - (y - y0) / (y1 - y0) * ph;
        let mut s = String::new();
        let _ = writeln!(
            s,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="12">"#
        );
        let _ = writeln!(s, r##"<rect width="{w}" height="{h}" fill="#ffffff"/>"##);
        let _ = writeln!(
            s,
            r#"<text x="{}" y="24" font-size="15" text-anchor="middle">{}</text>"#,
            left + pw / 2.0,
            escape(&self.title)
        );
        let _ = writeln!(s, r##"<rect x="{left}" y="{top}" width="{pw}" height="{ph}" fill="none" stroke="#444"/>"##);
        for (v, is_x) in
            ticks(x0, x1).into_iter().map(|v| (v, true)).chain(ticks(y0, y1).into_iter().map(|v| (v, false)))
        {
            if is_x {
                let _ = writeln!(
                    s,
                    r##"<line x1="{0:.1}" y1="{1}" x2="{0:.1}" y2="{2}" stroke="#444"/><text x="{0:.1}" y="{3}" text-anchor="middle">{4}</text>"##,
                    sx(v),
                    top + ph,
                    top + ph + 5.0,
                    top + ph + 18.0,
                    fmt_tick(v)
                );
            } else {
                let _ = writeln!(
                    s,
                    r##"<line x1="{1}" y1="{0:.1}" x2="{2}" y2="{0:.1}" stroke="#444"/><text x="{3}" y="{4:.1}" text-anchor="end">{5}</text>"##,
                    sy(v),
                    left - 5.0,
                    left,
                    left - 8.0,
                    sy(v) + 4.0,
                    fmt_tick(v)
                );
            }
        }
        // Points under the contours, small and translucent.
        for (class, p) in &self.points {
            let c = COLOURS[class % COLOURS.len()];
            let _ = writeln!(
                s,
                r#"<circle cx="{:.1}" cy="{:.1}" r="1.6" fill="{c}" fill-opacity="0.35"/>"#,
                sx(p[0]),
                sy(p[1])
            );
        }
        if let Some(r) = self.regions {
            let n = if self.grid == 0 { 120 } else { self.grid };
            for (ci, class) in r.classes.iter().enumerate() {
                let c = COLOURS[ci % COLOURS.len()];
                // Density on a grid of scaled coordinates, contoured at the threshold.
                let gx = |i: usize| x0 + (x1 - x0) * i as f64 / n as f64;
                let gy = |j: usize| y0 + (y1 - y0) * j as f64 / n as f64;
                let field: Vec<f64> = (0..=n)
                    .flat_map(|j| (0..=n).map(move |i| (i, j)))
                    .map(|(i, j)| class.kde.density([gx(i) * scale, gy(j) * scale]) - class.threshold)
                    .collect();
                let mut d = String::new();
                for seg in marching_squares(&field, n + 1, n + 1) {
                    let (a, b) = seg;
                    let (ax, ay) = (x0 + (x1 - x0) * a[0] / n as f64, y0 + (y1 - y0) * a[1] / n as f64);
                    let (bx, by) = (x0 + (x1 - x0) * b[0] / n as f64, y0 + (y1 - y0) * b[1] / n as f64);
                    let _ = write!(d, "M{:.1} {:.1}L{:.1} {:.1}", sx(ax), sy(ay), sx(bx), sy(by));
                }
                let _ = writeln!(s, r#"<path d="{d}" fill="none" stroke="{c}" stroke-width="2"/>"#);
                let (mx, my) = (class.mean[0] / scale, class.mean[1] / scale);
                let _ = writeln!(
                    s,
                    r##"<path d="M{0:.1} {1:.1}m-6 0h12m-6 -6v12" stroke="#000" stroke-width="2"/>"##,
                    sx(mx),
                    sy(my)
                );
            }
        }
        // Legend.
        for (i, l) in labels.iter().enumerate() {
            let y = top + 14.0 + i as f64 * 20.0;
            let c = COLOURS[i % COLOURS.len()];
            let _ = writeln!(
                s,
                r#"<rect x="{}" y="{}" width="14" height="14" fill="{c}"/><text x="{}" y="{}">{}</text>"#,
                left + pw + 14.0,
                y - 11.0,
                left + pw + 34.0,
                y,
                escape(l)
            );
        }
        if self.regions.is_some() {
            let y = top + 14.0 + labels.len() as f64 * 20.0 + 10.0;
            let _ = writeln!(
                s,
                r#"<text x="{}" y="{y}">lines: regions</text><text x="{}" y="{}">+: class means</text>"#,
                left + pw + 14.0,
                left + pw + 14.0,
                y + 18.0
            );
        }
        s.push_str("</svg>\n");
        s
    }
}

fn bounds(v: &[f64]) -> (f64, f64) {
    let lo = v.iter().cloned().filter(|x| x.is_finite()).fold(f64::INFINITY, f64::min);
    let hi = v.iter().cloned().filter(|x| x.is_finite()).fold(f64::NEG_INFINITY, f64::max);
    if !lo.is_finite() || !hi.is_finite() {
        return (-1.0, 1.0);
    }
    if hi - lo < 1e-9 { (lo - 1.0, hi + 1.0) } else { (lo, hi) }
}

fn ticks(lo: f64, hi: f64) -> Vec<f64> {
    let raw = (hi - lo) / 6.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * mag).find(|s| *s >= raw).unwrap_or(10.0 * mag);
    let mut v = (lo / step).ceil() * step;
    let mut out = Vec::new();
    while v <= hi + 1e-9 && out.len() < 20 {
        out.push(v);
        v += step;
    }
    out
}

fn fmt_tick(v: f64) -> String {
    let s = format!("{v:.2}");
    let s = s.trim_end_matches('0').trim_end_matches('.').to_string();
    if s == "-0" { "0".into() } else { s }
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// Marching squares over a `w x h` grid (row-major, values minus the level): line segments in
/// grid coordinates where the field crosses zero.
fn marching_squares(f: &[f64], w: usize, h: usize) -> Vec<([f64; 2], [f64; 2])> {
    let mut out = Vec::new();
    let at = |i: usize, j: usize| f[j * w + i];
    let lerp = |a: f64, b: f64| if (a - b).abs() < 1e-300 { 0.5 } else { a / (a - b) };
    for j in 0..h - 1 {
        for i in 0..w - 1 {
            let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
            let code = (a >= 0.0) as u8 | ((b >= 0.0) as u8) << 1 | ((c >= 0.0) as u8) << 2 | ((d >= 0.0) as u8) << 3;
            if code == 0 || code == 15 {
                continue;
            }
            let (x, y) = (i as f64, j as f64);
            let bottom = [x + lerp(a, b), y];
            let right = [x + 1.0, y + lerp(b, c)];
            let top = [x + 1.0 - lerp(c, d), y + 1.0];
            let left = [x, y + 1.0 - lerp(d, a)];
            let segs: &[([f64; 2], [f64; 2])] = match code {
                1 | 14 => &[(left, bottom)],
                2 | 13 => &[(bottom, right)],
                3 | 12 => &[(left, right)],
                4 | 11 => &[(right, top)],
                6 | 9 => &[(bottom, top)],
                7 | 8 => &[(left, top)],
                5 => &[(left, bottom), (right, top)],
                10 => &[(bottom, right), (top, left)],
                _ => &[],
            };
            out.extend_from_slice(segs);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gsm::DecisionRule;

    #[test]
    fn contour_of_a_disc_is_a_closed_ring() {
        // f = 1 - r² on a grid centred at (10, 10), radius 5 in grid units.
        let n = 21;
        let f: Vec<f64> = (0..n * n)
            .map(|k| {
                let (i, j) = ((k % n) as f64 - 10.0, (k / n) as f64 - 10.0);
                25.0 - (i * i + j * j)
            })
            .collect();
        let segs = marching_squares(&f, n, n);
        assert!(segs.len() > 20);
        for (a, b) in &segs {
            for p in [a, b] {
                let r = ((p[0] - 10.0).powi(2) + (p[1] - 10.0).powi(2)).sqrt();
                assert!((r - 5.0).abs() < 0.2, "{p:?} at r {r}");
            }
        }
    }

    #[test]
    fn svg_has_regions_points_and_legend() {
        let ring = |cx: f64| -> Vec<[f64; 2]> {
            (0..60)
                .map(|i| {
                    let a = i as f64 * 2.4;
                    let r = 0.3 * ((i as f64 + 0.5) / 60.0).sqrt();
                    [cx + r * a.cos(), r * a.sin()]
                })
                .collect()
        };
        let regions = GsmRegions::fit(
            DecisionRule::default(),
            vec!["towel".into(), "jeans & co".into()],
            &[ring(0.0), ring(2.0)],
        )
        .unwrap();
        let plot = GsmPlot {
            title: "t".into(),
            points: vec![(0, [0.0, 0.0]), (1, [2.0, 0.1])],
            regions: Some(&regions),
            labels: vec![],
            grid: 60,
        };
        let svg = plot.to_svg();
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        assert_eq!(svg.matches("<circle").count(), 2);
        assert_eq!(svg.matches(r#"stroke-width="2"/>"#).count(), 4, "two contours and two mean markers");
        assert!(svg.contains("jeans &amp; co"));
    }
}
