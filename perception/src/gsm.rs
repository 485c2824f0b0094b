//! The Garment Similarity Map decision rule (thesis section 4.2.1) and continuous perception.
//!
//! GarNet maps each depth frame to a point on a 2-D map. Per class, a Gaussian kernel density
//! estimate ([`Kde2`]) of the class's training points (scaled by [`DecisionRule::scale`]) defines
//! the class's *region*: where the density is at least the
//! [`region_percentile`](DecisionRule::region_percentile)-th percentile of the density at the
//! class's own training points (5 → the thesis's "95%" region). At frame `t` the *decision point*
//! is the mean of the points of frames `1..=t`; it votes for the region that holds it (the one with
//! the nearest class mean if several do, none if none does). From frame
//! [`min_frames`](DecisionRule::min_frames) on, as soon as one class holds at least
//! [`vote_share`](DecisionRule::vote_share) of the votes counted over all frames so far (frames
//! without a vote stay in the denominator), that class is the answer: **early stop**.
//!
//! ```
//! use drape_perception::gsm::{ContinuousPerception, Decision, DecisionRule, GsmRegions};
//! use std::sync::Arc;
//!
//! // Two clusters of training points on the map (filled discs of radius 0.3).
//! let disc = |cx: f64| (0..60).map(move |i| {
//!     let (a, r) = (i as f64 * 2.4, 0.3 * (i as f64 / 60.0).sqrt());
//!     [cx + r * a.cos(), r * a.sin()]
//! });
//! let regions = GsmRegions::fit(
//!     DecisionRule::default(),
//!     vec!["a".into(), "b".into()],
//!     &[disc(0.0).collect(), disc(5.0).collect()],
//! ).unwrap();
//! let mut cp = ContinuousPerception::new(Arc::new(regions));
//! let mut d = Decision::Pending { frames: 0 };
//! for _ in 0..25 { d = cp.feed_point([5.05, 0.02]).unwrap(); }
//! assert_eq!(d, Decision::Decided { class: 1, frames: 20, vote_share: 1.0 });
//! ```

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::kde::{self, Bandwidth, Kde2, KdeError};

/// The thresholds of the decision rule. `Default` is the thesis's rule.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct DecisionRule {
    /// GSM points are multiplied by this before the density estimate (the authors used 10).
    pub scale: f64,
    /// Kernel bandwidth rule (Scott's, as scipy's default).
    pub bandwidth: Bandwidth,
    /// A class region is where the density is at least this percentile (0..100) of the density at
    /// the class's own training points: 5 gives the "95%" region.
    pub region_percentile: f64,
    /// No decision before this many frames (20).
    pub min_frames: usize,
    /// The share of votes (over all frames so far) one class needs (0.8).
    pub vote_share: f64,
}

impl Default for DecisionRule {
    fn default() -> DecisionRule {
        DecisionRule {
            scale: 10.0,
            bandwidth: Bandwidth::Scott,
            region_percentile: 5.0,
            min_frames: 20,
            vote_share: 0.8,
        }
    }
}

/// Why regions could not be fitted or a point not judged.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GsmError {
    /// A threshold out of range.
    #[error("decision rule: {0}")]
    Rule(String),
    /// Class labels and point sets differ in number, or no class at all.
    #[error(
        "{labels} class labels for {sets} sets of training points; give one label per class (and at least one class)"
    )]
    Classes {
        /// Labels given.
        labels: usize,
        /// Point sets given.
        sets: usize,
    },
    /// A class's density estimate failed.
    #[error("class `{class}`: {source}")]
    Kde {
        /// The class label.
        class: String,
        /// The cause.
        source: KdeError,
    },
    /// A fed point is NaN or infinite.
    #[error("GSM point ({0}, {1}) is not finite (the network produced NaN or infinity)")]
    NotFinite(f64, f64),
}

impl DecisionRule {
    /// Checks every threshold.
    pub fn validate(&self) -> Result<(), GsmError> {
        if !(self.scale.is_finite() && self.scale > 0.0) {
            return Err(GsmError::Rule(format!("scale {} must be a positive number", self.scale)));
        }
        if !(0.0..100.0).contains(&self.region_percentile) {
            return Err(GsmError::Rule(format!(
                "region percentile {} must be in 0..100 (5 gives the thesis's 95% region)",
                self.region_percentile
            )));
        }
        if self.min_frames == 0 {
            return Err(GsmError::Rule("min_frames must be at least 1 (the thesis uses 20)".into()));
        }
        if !(self.vote_share > 0.0 && self.vote_share <= 1.0) {
            return Err(GsmError::Rule(format!(
                "vote share {} must be in (0, 1] (the thesis uses 0.8)",
                self.vote_share
            )));
        }
        if let Bandwidth::Factor(f) = self.bandwidth
            && !(f.is_finite() && f > 0.0)
        {
            return Err(GsmError::Rule(format!("bandwidth factor {f} must be a positive number")));
        }
        Ok(())
    }
}

/// One class's region on the map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClassRegion {
    /// The class label (`towel`, `heavy`, ...).
    pub label: String,
    /// Mean of the class's training points, in scaled units.
    pub mean: [f64; 2],
    /// Density threshold: the region is `density >= threshold`.
    pub threshold: f64,
    /// The density estimate over the class's scaled training points.
    pub kde: Kde2,
}

impl ClassRegion {
    /// Whether the region holds `scaled` (a point already multiplied by the rule's scale).
    pub fn holds_scaled(&self, scaled: [f64; 2]) -> bool {
        self.kde.density(scaled) >= self.threshold
    }
}

/// The fitted regions of every class, with the rule that uses them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GsmRegions {
    /// The thresholds.
    pub rule: DecisionRule,
    /// One region per class, in class order.
    pub classes: Vec<ClassRegion>,
}

impl GsmRegions {
    /// Fits one region per class to its training points (unscaled GSM coordinates).
    pub fn fit(rule: DecisionRule, labels: Vec<String>, points: &[Vec<[f64; 2]>]) -> Result<GsmRegions, GsmError> {
        rule.validate()?;
        if labels.len() != points.len() || labels.is_empty() {
            return Err(GsmError::Classes { labels: labels.len(), sets: points.len() });
        }
        let mut classes = Vec::with_capacity(labels.len());
        for (label, pts) in labels.into_iter().zip(points) {
            let scaled: Vec<[f64; 2]> = pts.iter().map(|p| [p[0] * rule.scale, p[1] * rule.scale]).collect();
            let kde =
                Kde2::fit(&scaled, rule.bandwidth).map_err(|source| GsmError::Kde { class: label.clone(), source })?;
            let own = kde.density_at_points();
            // `own` is non-empty (fit needs 3 points) and the percentile is in range (validated).
            let threshold = kde::percentile(&own, rule.region_percentile).unwrap_or(0.0);
            classes.push(ClassRegion { label, mean: kde.mean(), threshold, kde });
        }
        Ok(GsmRegions { rule, classes })
    }

    /// The class labels, in class order.
    pub fn labels(&self) -> Vec<&str> {
        self.classes.iter().map(|c| c.label.as_str()).collect()
    }

    /// Which class a decision point (unscaled) votes for: the region that holds it, the one with
    /// the nearest class mean if several do, `None` if none does.
    pub fn vote(&self, point: [f64; 2]) -> Option<usize> {
        let s = [point[0] * self.rule.scale, point[1] * self.rule.scale];
        let mut best: Option<(usize, f64)> = None;
        for (i, c) in self.classes.iter().enumerate() {
            if c.holds_scaled(s) {
                let d = (s[0] - c.mean[0]).powi(2) + (s[1] - c.mean[1]).powi(2);
                if best.is_none_or(|(_, bd)| d < bd) {
                    best = Some((i, d));
                }
            }
        }
        best.map(|(i, _)| i)
    }

    /// The classes whose region holds the (unscaled) point.
    pub fn holding(&self, point: [f64; 2]) -> Vec<usize> {
        let s = [point[0] * self.rule.scale, point[1] * self.rule.scale];
        (0..self.classes.len()).filter(|&i| self.classes[i].holds_scaled(s)).collect()
    }

    /// Runs the early-stop rule over a whole sequence of points and returns the final decision
    /// (`Decided` at the frame it was made, or `Unknown` after the last frame).
    pub fn decide(self: &Arc<Self>, points: &[[f64; 2]]) -> Result<Decision, GsmError> {
        let mut cp = ContinuousPerception::new(Arc::clone(self));
        for p in points {
            if let d @ Decision::Decided { .. } = cp.feed_point(*p)? {
                return Ok(d);
            }
        }
        Ok(cp.finish())
    }
}

/// What continuous perception knows so far.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Decision {
    /// Not decided yet after `frames` frames.
    Pending {
        /// Frames seen.
        frames: usize,
    },
    /// Early stop: `class` (an index in class order) holds `vote_share` of the votes of the first
    /// `frames` frames.
    Decided {
        /// The class index.
        class: usize,
        /// Frames seen when the decision was made.
        frames: usize,
        /// Its share of the votes (0..=1), frames without a vote counted.
        vote_share: f64,
    },
    /// The sequence ended without a decision.
    Unknown {
        /// Frames seen.
        frames: usize,
    },
}

impl Decision {
    /// The decided class, if any.
    pub fn class(&self) -> Option<usize> {
        match self {
            Decision::Decided { class, .. } => Some(*class),
            _ => None,
        }
    }
}

/// The online early-stop rule: feed it one GSM point per frame.
///
/// Once a decision is made it sticks: later frames are ignored until [`reset`](Self::reset).
#[derive(Debug, Clone)]
pub struct ContinuousPerception {
    regions: Arc<GsmRegions>,
    sum: [f64; 2],
    frames: usize,
    votes: Vec<usize>,
    decided: Option<Decision>,
}

impl ContinuousPerception {
    /// A fresh observer over fitted regions.
    pub fn new(regions: Arc<GsmRegions>) -> ContinuousPerception {
        let n = regions.classes.len();
        ContinuousPerception { regions, sum: [0.0; 2], frames: 0, votes: vec![0; n], decided: None }
    }

    /// The regions in use.
    pub fn regions(&self) -> &Arc<GsmRegions> {
        &self.regions
    }

    /// Forgets every frame (a new garment).
    pub fn reset(&mut self) {
        self.sum = [0.0; 2];
        self.frames = 0;
        self.votes.iter_mut().for_each(|v| *v = 0);
        self.decided = None;
    }

    /// Frames counted so far.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Votes per class so far.
    pub fn votes(&self) -> &[usize] {
        &self.votes
    }

    /// The current decision point (mean of the points so far), if any frame was fed.
    pub fn decision_point(&self) -> Option<[f64; 2]> {
        (self.frames > 0).then(|| [self.sum[0] / self.frames as f64, self.sum[1] / self.frames as f64])
    }

    /// Feeds the GSM point of the next frame.
    pub fn feed_point(&mut self, point: [f64; 2]) -> Result<Decision, GsmError> {
        if let Some(d) = self.decided {
            return Ok(d);
        }
        if !point[0].is_finite() || !point[1].is_finite() {
            return Err(GsmError::NotFinite(point[0], point[1]));
        }
        self.sum[0] += point[0];
        self.sum[1] += point[1];
        self.frames += 1;
        let dp = [self.sum[0] / self.frames as f64, self.sum[1] / self.frames as f64];
        if let Some(c) = self.regions.vote(dp) {
            self.votes[c] += 1;
        }
        let rule = &self.regions.rule;
        if self.frames >= rule.min_frames {
            // The class with the most votes (the lowest index on a tie); with a share above 1/2
            // at most one class can pass anyway.
            let (class, &count) = self.votes.iter().enumerate().rev().max_by_key(|(_, v)| **v).unwrap_or((0, &0));
            let share = count as f64 / self.frames as f64;
            if count > 0 && share >= rule.vote_share {
                let d = Decision::Decided { class, frames: self.frames, vote_share: share };
                self.decided = Some(d);
                return Ok(d);
            }
        }
        Ok(Decision::Pending { frames: self.frames })
    }

    /// The decision now: `Decided` if one was made, otherwise `Pending`.
    pub fn status(&self) -> Decision {
        self.decided.unwrap_or(Decision::Pending { frames: self.frames })
    }

    /// Ends the sequence: `Decided` if a decision was made, `Unknown` otherwise.
    pub fn finish(&self) -> Decision {
        self.decided.unwrap_or(Decision::Unknown { frames: self.frames })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A deterministic cloud of `n` points around `c` with spread `s`.
    fn cloud(c: [f64; 2], s: f64, n: usize) -> Vec<[f64; 2]> {
        (0..n)
            .map(|i| {
                let a = i as f64 * 2.399963; // golden angle: an even, non-degenerate spread
                let r = s * ((i as f64 + 0.5) / n as f64).sqrt();
                [c[0] + r * a.cos(), c[1] + r * a.sin()]
            })
            .collect()
    }

    fn three() -> Arc<GsmRegions> {
        let sets = vec![cloud([0.0, 0.0], 0.5, 200), cloud([3.0, 0.0], 0.5, 200), cloud([0.0, 3.0], 0.5, 200)];
        Arc::new(GsmRegions::fit(DecisionRule::default(), vec!["a".into(), "b".into(), "c".into()], &sets).unwrap())
    }

    #[test]
    fn regions_hold_their_own_points() {
        let r = three();
        for (i, c) in r.classes.iter().enumerate() {
            let own = c.kde.density_at_points();
            let inside = own.iter().filter(|&&d| d >= c.threshold).count() as f64 / own.len() as f64;
            assert!((inside - 0.95).abs() < 0.01, "class {i}: {inside}");
        }
        assert_eq!(r.vote([0.0, 0.0]), Some(0));
        assert_eq!(r.vote([3.0, 0.1]), Some(1));
        assert_eq!(r.vote([0.1, 3.0]), Some(2));
        assert_eq!(r.vote([1.5, 1.5]), None);
        assert_eq!(r.vote([30.0, 30.0]), None);
    }

    #[test]
    fn overlapping_regions_vote_for_the_nearest_mean() {
        let sets = vec![cloud([0.0, 0.0], 1.0, 300), cloud([0.6, 0.0], 1.0, 300)];
        let r = GsmRegions::fit(DecisionRule::default(), vec!["a".into(), "b".into()], &sets).unwrap();
        assert_eq!(r.holding([0.25, 0.0]), vec![0, 1]);
        assert_eq!(r.vote([0.25, 0.0]), Some(0));
        assert_eq!(r.vote([0.35, 0.0]), Some(1));
    }

    #[test]
    fn early_stop_at_frame_twenty() {
        let r = three();
        let mut cp = ContinuousPerception::new(r);
        for t in 1..20 {
            assert_eq!(cp.feed_point([3.0, 0.0]).unwrap(), Decision::Pending { frames: t });
        }
        assert_eq!(cp.feed_point([3.0, 0.0]).unwrap(), Decision::Decided { class: 1, frames: 20, vote_share: 1.0 });
        // The decision sticks.
        assert_eq!(cp.feed_point([0.0, 0.0]).unwrap().class(), Some(1));
        assert_eq!(cp.finish().class(), Some(1));
    }

    #[test]
    fn frames_without_votes_stay_in_the_denominator() {
        let r = three();
        let mut cp = ContinuousPerception::new(r.clone());
        // Three frames in the gap between the clusters: no region holds the decision point.
        for _ in 0..3 {
            cp.feed_point([1.5, 1.5]).unwrap();
        }
        assert_eq!(cp.votes(), &[0, 0, 0]);
        // Then frames of class a: the decision point (4.5 / t on each axis) enters a's region
        // after some frames, and a needs 80% of *all* frames, the early unvoted ones included.
        let mut decided = None;
        for _ in 0..200 {
            if let d @ Decision::Decided { .. } = cp.feed_point([0.0, 0.0]).unwrap() {
                decided = Some(d);
                break;
            }
        }
        let Some(Decision::Decided { class, frames, vote_share }) = decided else { panic!("no decision") };
        assert_eq!(class, 0);
        let votes = cp.votes()[0];
        assert_eq!(vote_share, votes as f64 / frames as f64);
        assert!(vote_share >= 0.8 && frames > 20 && votes < frames, "{frames} {votes}");
    }

    #[test]
    fn alternating_evidence_stays_unknown() {
        let r = three();
        // Decision point alternates between a and b regions only if the mean moves: feed pairs
        // that keep the mean in the gap between clusters -> no votes, unknown.
        let pts: Vec<[f64; 2]> = (0..60).map(|i| if i % 2 == 0 { [0.0, 0.0] } else { [3.0, 0.0] }).collect();
        assert_eq!(r.decide(&pts).unwrap(), Decision::Unknown { frames: 60 });
        // A scripted sequence: 12 frames of b, then a. The decision point (x = 36 / t) leaves b's
        // region (radius ~0.5-0.7) by frame 15, so b has at most 15 of 20 votes (< 80%), and it
        // reaches a's region only after frame 60: unknown.
        let mut seq = vec![[3.0, 0.0]; 12];
        seq.extend(vec![[0.0, 0.0]; 48]);
        let d = r.decide(&seq).unwrap();
        assert!(matches!(d, Decision::Unknown { frames: 60 }), "{d:?}");
    }

    #[test]
    fn thresholds_are_configurable() {
        let sets = vec![cloud([0.0, 0.0], 0.5, 200), cloud([3.0, 0.0], 0.5, 200)];
        let rule = DecisionRule { min_frames: 5, vote_share: 0.6, ..DecisionRule::default() };
        let r = Arc::new(GsmRegions::fit(rule, vec!["a".into(), "b".into()], &sets).unwrap());
        let mut seq = vec![[3.0, 0.0]; 3];
        seq.extend(vec![[20.0, 20.0]; 2]);
        seq.extend(vec![[3.0, 0.0]; 10]);
        let d = r.decide(&seq).unwrap();
        assert!(matches!(d, Decision::Decided { class: 1, frames, .. } if frames >= 5), "{d:?}");
        for bad in [
            DecisionRule { vote_share: 0.0, ..rule },
            DecisionRule { vote_share: 1.5, ..rule },
            DecisionRule { min_frames: 0, ..rule },
            DecisionRule { region_percentile: 100.0, ..rule },
            DecisionRule { scale: f64::NAN, ..rule },
        ] {
            assert!(GsmRegions::fit(bad, vec!["a".into(), "b".into()], &sets).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn errors_name_the_class_and_nan() {
        let sets = vec![cloud([0.0, 0.0], 0.5, 200), vec![[1.0, 1.0]; 2]];
        let e = GsmRegions::fit(DecisionRule::default(), vec!["a".into(), "b".into()], &sets).unwrap_err();
        assert!(e.to_string().contains("class `b`"), "{e}");
        assert!(GsmRegions::fit(DecisionRule::default(), vec!["a".into()], &sets).is_err());
        let mut cp = ContinuousPerception::new(three());
        assert!(cp.feed_point([f64::NAN, 0.0]).is_err());
        assert_eq!(cp.frames(), 0);
    }

    #[test]
    fn regions_round_trip_through_ron() {
        let r = three();
        let text = ron::to_string(&*r).unwrap();
        let back: GsmRegions = ron::from_str(&text).unwrap();
        assert_eq!(back.vote([3.0, 0.0]), Some(1));
        assert_eq!(back.classes[2].threshold, r.classes[2].threshold);
    }
}
