//! Units of the language and their SI factors.

use std::fmt;

/// The kinds of quantity the language has.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Kind {
    /// Metres.
    Length,
    /// Radians.
    Angle,
    /// Seconds.
    Duration,
    /// Metres per second.
    Speed,
}

impl Kind {
    /// "a length", ...
    pub fn article(self) -> &'static str {
        match self {
            Kind::Length => "a length",
            Kind::Angle => "an angle",
            Kind::Duration => "a duration",
            Kind::Speed => "a speed",
        }
    }

    /// An example literal, for help texts.
    pub fn example(self) -> &'static str {
        match self {
            Kind::Length => "8 cm",
            Kind::Angle => "90 deg",
            Kind::Duration => "2 s",
            Kind::Speed => "10 cm/s",
        }
    }

    /// The units of this kind.
    pub fn units(self) -> Vec<&'static str> {
        UNITS.iter().filter(|u| u.1 == self).map(|u| u.0).collect()
    }
}

impl fmt::Display for Kind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Kind::Length => "length",
            Kind::Angle => "angle",
            Kind::Duration => "duration",
            Kind::Speed => "speed",
        })
    }
}

/// Unit name, kind, and the SI value of one unit as `numerator / denominator` (so that `95 cm` is
/// exactly the double nearest 0.95, not `95 * 0.01`).
pub const UNITS: &[(&str, Kind, f64, f64)] = &[
    ("m", Kind::Length, 1.0, 1.0),
    ("cm", Kind::Length, 1.0, 100.0),
    ("mm", Kind::Length, 1.0, 1000.0),
    ("deg", Kind::Angle, std::f64::consts::PI, 180.0),
    ("rad", Kind::Angle, 1.0, 1.0),
    ("s", Kind::Duration, 1.0, 1.0),
    ("ms", Kind::Duration, 1.0, 1000.0),
    ("m/s", Kind::Speed, 1.0, 1.0),
    ("cm/s", Kind::Speed, 1.0, 100.0),
    ("mm/s", Kind::Speed, 1.0, 1000.0),
];

/// The kind of a unit and a function to SI.
pub fn unit(name: &str) -> Option<(Kind, Conversion)> {
    UNITS.iter().find(|u| u.0 == name).map(|u| (u.1, Conversion { numerator: u.2, denominator: u.3 }))
}

/// `value * numerator / denominator`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Conversion {
    numerator: f64,
    denominator: f64,
}

impl Conversion {
    /// The SI value of `value` of this unit.
    pub fn to_si(self, value: f64) -> f64 {
        value * self.numerator / self.denominator
    }
}

/// The known unit closest to `name`, preferring units of `kind`.
pub fn suggest(name: &str, kind: Option<Kind>) -> Option<&'static str> {
    let lower = name.to_ascii_lowercase();
    if let Some(u) = UNITS.iter().find(|u| u.0 == lower) {
        return Some(u.0);
    }
    UNITS
        .iter()
        .map(|u| {
            let bonus = if Some(u.1) == kind { 0.05 } else { 0.0 };
            (strsim::jaro_winkler(&lower, u.0) + bonus, u.0)
        })
        .filter(|(s, _)| *s > 0.75)
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, n)| n)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn units_and_suggestions() {
        let (kind, cm) = unit("cm").unwrap();
        assert_eq!((kind, cm.to_si(95.0)), (Kind::Length, 0.95));
        assert_eq!(unit("deg").unwrap().1.to_si(180.0), std::f64::consts::PI);
        assert_eq!(unit("km"), None);
        assert_eq!(suggest("CM", None), Some("cm"));
        assert_eq!(suggest("cms", Some(Kind::Length)), Some("cm"));
        assert_eq!(suggest("degs", None), Some("deg"));
        assert_eq!(suggest("cm/sec", Some(Kind::Speed)), Some("cm/s"));
        assert_eq!(suggest("parsec", None), None);
        assert_eq!(Kind::Length.units(), ["m", "cm", "mm"]);
    }
}
