//! Two-dimensional Gaussian kernel density estimation, as `scipy.stats.gaussian_kde` does it.
//!
//! The kernel is a full-covariance Gaussian whose covariance is the data's covariance (unbiased,
//! `ddof = 1`) times `factor²`, with `factor` from Scott's rule `n^(-1/(d+4))` (d = 2) unless told
//! otherwise. The thesis (section 4.2.1) fits one such estimate per garment cluster on the GSM.

use serde::{Deserialize, Serialize};

/// How the kernel bandwidth factor is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Bandwidth {
    /// Scott's rule, `n^(-1/6)` in two dimensions (scipy's default).
    Scott,
    /// Silverman's rule, `(n (d + 2) / 4)^(-1/(d+4))` (in two dimensions the same as Scott's).
    Silverman,
    /// A fixed factor that multiplies the data's covariance's square root.
    Factor(f64),
}

impl Bandwidth {
    /// The factor for `n` points.
    pub fn factor(self, n: usize) -> f64 {
        let n = n as f64;
        match self {
            Bandwidth::Scott => n.powf(-1.0 / 6.0),
            Bandwidth::Silverman => (n * 4.0 / 4.0).powf(-1.0 / 6.0),
            Bandwidth::Factor(f) => f,
        }
    }
}

/// Why a density estimate could not be fitted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum KdeError {
    /// Too few points for a covariance.
    #[error("a kernel density estimate needs at least 3 points, got {0}")]
    TooFewPoints(usize),
    /// A coordinate is NaN or infinite.
    #[error("point {index} is not finite: ({x}, {y})")]
    NotFinite {
        /// Index of the point.
        index: usize,
        /// Its x.
        x: f64,
        /// Its y.
        y: f64,
    },
    /// The points lie on a line (or on one point): the covariance is singular.
    #[error(
        "the {0} points lie on a line or a single point: their covariance is singular; give points that spread in 2-D"
    )]
    Singular(usize),
    /// A bandwidth factor that is not a positive number.
    #[error("bandwidth factor {0} is not a positive finite number")]
    BadFactor(f64),
}

/// A fitted Gaussian kernel density estimate over 2-D points.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "KdeData", into = "KdeData")]
pub struct Kde2 {
    points: Vec<[f64; 2]>,
    bandwidth: Bandwidth,
    factor: f64,
    data_covariance: [[f64; 2]; 2],
    // Derived: inverse kernel covariance and the normalising constant 1 / (n 2π sqrt(det)).
    inv: [[f64; 2]; 2],
    norm: f64,
}

/// The serialised form of [`Kde2`]: the points and the bandwidth rule; the rest is recomputed.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct KdeData {
    bandwidth: Bandwidth,
    points: Vec<[f64; 2]>,
}

impl TryFrom<KdeData> for Kde2 {
    type Error = KdeError;
    fn try_from(d: KdeData) -> Result<Kde2, KdeError> {
        Kde2::fit(&d.points, d.bandwidth)
    }
}

impl From<Kde2> for KdeData {
    fn from(k: Kde2) -> KdeData {
        KdeData { bandwidth: k.bandwidth, points: k.points }
    }
}

impl Kde2 {
    /// Fits an estimate to `points`.
    pub fn fit(points: &[[f64; 2]], bandwidth: Bandwidth) -> Result<Kde2, KdeError> {
        let n = points.len();
        if n < 3 {
            return Err(KdeError::TooFewPoints(n));
        }
        for (index, p) in points.iter().enumerate() {
            if !p[0].is_finite() || !p[1].is_finite() {
                return Err(KdeError::NotFinite { index, x: p[0], y: p[1] });
            }
        }
        let factor = bandwidth.factor(n);
        if !(factor.is_finite() && factor > 0.0) {
            return Err(KdeError::BadFactor(factor));
        }
        let mean = mean(points);
        let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
        for p in points {
            let (dx, dy) = (p[0] - mean[0], p[1] - mean[1]);
            sxx += dx * dx;
            sxy += dx * dy;
            syy += dy * dy;
        }
        let d = (n - 1) as f64;
        let data_covariance = [[sxx / d, sxy / d], [sxy / d, syy / d]];
        let f2 = factor * factor;
        let (a, b, c) = (data_covariance[0][0] * f2, data_covariance[0][1] * f2, data_covariance[1][1] * f2);
        let det = a * c - b * b;
        // Relative test: a covariance whose determinant vanishes against its scale is singular.
        if det.is_nan() || det <= 1e-12 * (a * c).max(f64::MIN_POSITIVE) {
            return Err(KdeError::Singular(n));
        }
        let inv = [[c / det, -b / det], [-b / det, a / det]];
        let norm = 1.0 / (n as f64 * 2.0 * std::f64::consts::PI * det.sqrt());
        Ok(Kde2 { points: points.to_vec(), bandwidth, factor, data_covariance, inv, norm })
    }

    /// The density at `x`.
    pub fn density(&self, x: [f64; 2]) -> f64 {
        let [[i00, i01], [_, i11]] = self.inv;
        let mut sum = 0.0;
        for p in &self.points {
            let (dx, dy) = (x[0] - p[0], x[1] - p[1]);
            let m = i00 * dx * dx + 2.0 * i01 * dx * dy + i11 * dy * dy;
            sum += (-0.5 * m).exp();
        }
        sum * self.norm
    }

    /// The density at each of the estimate's own points.
    pub fn density_at_points(&self) -> Vec<f64> {
        self.points.iter().map(|p| self.density(*p)).collect()
    }

    /// The bandwidth factor in use.
    pub fn factor(&self) -> f64 {
        self.factor
    }

    /// The bandwidth rule.
    pub fn bandwidth(&self) -> Bandwidth {
        self.bandwidth
    }

    /// The kernel covariance: the data covariance times `factor²`.
    pub fn kernel_covariance(&self) -> [[f64; 2]; 2] {
        let f2 = self.factor * self.factor;
        self.data_covariance.map(|row| row.map(|v| v * f2))
    }

    /// The data covariance (unbiased).
    pub fn data_covariance(&self) -> [[f64; 2]; 2] {
        self.data_covariance
    }

    /// The points the estimate was fitted to.
    pub fn points(&self) -> &[[f64; 2]] {
        &self.points
    }

    /// The mean of the points.
    pub fn mean(&self) -> [f64; 2] {
        mean(&self.points)
    }
}

/// The mean of 2-D points (zero for none).
pub fn mean(points: &[[f64; 2]]) -> [f64; 2] {
    if points.is_empty() {
        return [0.0, 0.0];
    }
    let n = points.len() as f64;
    let (sx, sy) = points.iter().fold((0.0, 0.0), |(sx, sy), p| (sx + p[0], sy + p[1]));
    [sx / n, sy / n]
}

/// The `q`-th percentile (0..=100) of `values` with linear interpolation between order statistics
/// (numpy's default `method="linear"`). `None` for no values or a `q` out of range.
pub fn percentile(values: &[f64], q: f64) -> Option<f64> {
    if values.is_empty() || !(0.0..=100.0).contains(&q) {
        return None;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let pos = q / 100.0 * (v.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = pos.ceil() as usize;
    let t = pos - lo as f64;
    Some(v[lo] + (v[hi] - v[lo]) * t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Samples a correlated Gaussian with a Box-Muller transform.
    fn gaussian(n: usize, mean: [f64; 2], l: [[f64; 2]; 2], seed: u64) -> Vec<[f64; 2]> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                let (u1, u2): (f64, f64) = (rng.random::<f64>().max(1e-300), rng.random());
                let r = (-2.0 * u1.ln()).sqrt();
                let (z0, z1) =
                    (r * (2.0 * std::f64::consts::PI * u2).cos(), r * (2.0 * std::f64::consts::PI * u2).sin());
                [mean[0] + l[0][0] * z0, mean[1] + l[1][0] * z0 + l[1][1] * z1]
            })
            .collect()
    }

    fn analytic(x: [f64; 2], mean: [f64; 2], cov: [[f64; 2]; 2]) -> f64 {
        let det = cov[0][0] * cov[1][1] - cov[0][1] * cov[1][0];
        let (dx, dy) = (x[0] - mean[0], x[1] - mean[1]);
        let m = (cov[1][1] * dx * dx - 2.0 * cov[0][1] * dx * dy + cov[0][0] * dy * dy) / det;
        (-0.5 * m).exp() / (2.0 * std::f64::consts::PI * det.sqrt())
    }

    #[test]
    fn matches_an_analytic_gaussian() {
        // Cholesky factor of cov = [[4, 1.2], [1.2, 1]].
        let l = [[2.0, 0.0], [0.6, 0.8]];
        let cov = [[4.0, 1.2], [1.2, 1.0]];
        let mean = [3.0, -1.0];
        let n = 100_000;
        let pts = gaussian(n, mean, l, 7);
        let kde = Kde2::fit(&pts, Bandwidth::Scott).unwrap();
        // Scott's factor, and the fitted covariance near the true one.
        assert!((kde.factor() - (n as f64).powf(-1.0 / 6.0)).abs() < 1e-12);
        let c = kde.data_covariance();
        assert!((c[0][0] - 4.0).abs() < 0.15 && (c[0][1] - 1.2).abs() < 0.08 && (c[1][1] - 1.0).abs() < 0.05, "{c:?}");
        // The KDE estimates the density smoothed by its kernel: compare against N(mean, cov + H).
        let h = kde.kernel_covariance();
        let smoothed = [[cov[0][0] + h[0][0], cov[0][1] + h[0][1]], [cov[1][0] + h[1][0], cov[1][1] + h[1][1]]];
        // Sampling noise at one point is a few per cent (scipy's gaussian_kde shows the same), so
        // each point gets 8% and the mean over points 3%.
        let offsets =
            [(0.0, 0.0), (1.0, 0.5), (-2.0, -0.5), (2.5, 1.5), (0.0, -1.2), (-1.0, 0.0), (1.5, -0.3), (-3.0, -1.0)];
        let mut total = 0.0;
        for &(dx, dy) in &offsets {
            let x = [mean[0] + dx, mean[1] + dy];
            let (got, want) = (kde.density(x), analytic(x, mean, smoothed));
            let rel = (got - want).abs() / want;
            assert!(rel < 0.08, "at {x:?}: kde {got} vs analytic {want}");
            total += rel;
        }
        assert!(total / (offsets.len() as f64) < 0.03, "mean relative error {}", total / offsets.len() as f64);
        // Far away the density vanishes.
        assert!(kde.density([40.0, 40.0]) < 1e-30);
    }

    #[test]
    fn density_integrates_to_one() {
        let pts = vec![[0.0, 0.0], [1.0, 0.2], [0.3, 1.1], [-0.5, 0.4], [0.8, -0.6]];
        let kde = Kde2::fit(&pts, Bandwidth::Scott).unwrap();
        let (lo, hi, steps) = (-6.0, 7.0, 400);
        let step = (hi - lo) / steps as f64;
        let mut total = 0.0;
        for i in 0..steps {
            for j in 0..steps {
                total += kde.density([lo + (i as f64 + 0.5) * step, lo + (j as f64 + 0.5) * step]) * step * step;
            }
        }
        assert!((total - 1.0).abs() < 1e-3, "{total}");
    }

    #[test]
    fn bad_inputs_are_errors() {
        assert_eq!(Kde2::fit(&[[0.0, 0.0], [1.0, 1.0]], Bandwidth::Scott), Err(KdeError::TooFewPoints(2)));
        assert_eq!(Kde2::fit(&[[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]], Bandwidth::Scott), Err(KdeError::Singular(3)));
        assert!(matches!(
            Kde2::fit(&[[0.0, 0.0], [f64::NAN, 1.0], [2.0, 0.0]], Bandwidth::Scott),
            Err(KdeError::NotFinite { index: 1, .. })
        ));
        assert!(Kde2::fit(&[[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]], Bandwidth::Factor(0.0)).is_err());
    }

    #[test]
    fn numpy_percentile_semantics() {
        let v = [4.0, 1.0, 3.0, 2.0, 5.0];
        assert_eq!(percentile(&v, 0.0), Some(1.0));
        assert_eq!(percentile(&v, 100.0), Some(5.0));
        assert_eq!(percentile(&v, 50.0), Some(3.0));
        // numpy.percentile([1,2,3,4,5], 5) == 1.2
        assert!((percentile(&v, 5.0).unwrap() - 1.2).abs() < 1e-12);
        assert_eq!(percentile(&[], 5.0), None);
        assert_eq!(percentile(&v, 101.0), None);
    }

    #[test]
    fn serde_round_trip_recomputes() {
        let pts = gaussian(50, [0.0, 0.0], [[1.0, 0.0], [0.3, 0.5]], 1);
        let kde = Kde2::fit(&pts, Bandwidth::Scott).unwrap();
        let text = ron::to_string(&kde).unwrap();
        let back: Kde2 = ron::from_str(&text).unwrap();
        assert_eq!(back.density([0.1, 0.2]), kde.density([0.1, 0.2]));
    }
}
