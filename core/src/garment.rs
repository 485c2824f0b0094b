//! Garment shapes and known configurations.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// One of the five garment shapes of the thesis.
///
/// The declaration order is the class order used everywhere in drape (perception class indices,
/// one-hot vectors, tables). It is both the order of the thesis authors' GarNet labels
/// (1 = pant/jeans, 2 = shirt, 3 = sweater, 4 = towel, 5 = t-shirt) and alphabetical order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Shape {
    /// Jeans (the authors' "pant" / "jean").
    Jeans,
    /// Long-sleeved shirt.
    Shirt,
    /// Long-sleeved sweater, heavier and softer than a shirt.
    Sweater,
    /// Towel: one rectangular layer.
    Towel,
    /// T-shirt.
    Tshirt,
}

impl Shape {
    /// All shapes, in class order.
    pub const ALL: [Shape; 5] = [Shape::Jeans, Shape::Shirt, Shape::Sweater, Shape::Towel, Shape::Tshirt];

    /// The class index (0..5) of this shape.
    pub fn index(self) -> usize {
        self as usize
    }

    /// The shape with class index `i`, if `i < 5`.
    pub fn from_index(i: usize) -> Option<Shape> {
        Shape::ALL.get(i).copied()
    }

    /// The canonical lowercase name, as written in strategies (`jeans`, `tshirt`, ...).
    pub fn name(self) -> &'static str {
        match self {
            Shape::Jeans => "jeans",
            Shape::Shirt => "shirt",
            Shape::Sweater => "sweater",
            Shape::Towel => "towel",
            Shape::Tshirt => "tshirt",
        }
    }

    /// The canonical names of all shapes, for "did you mean" hints.
    pub fn names() -> [&'static str; 5] {
        Shape::ALL.map(Shape::name)
    }
}

impl fmt::Display for Shape {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A string that names no shape, no configuration or no strategy.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ParseError {
    /// Not one of the five shapes (or their aliases).
    #[error("unknown garment shape `{0}` (expected one of jeans, shirt, sweater, towel, tshirt)")]
    Shape(String),
    /// Not a number from 1 to 10.
    #[error("known configuration `{0}` is not a number from 1 to 10")]
    Configuration(String),
    /// Not of the form `shape/N`.
    #[error("strategy id `{0}` is not of the form shape/N, e.g. towel/3")]
    StrategyId(String),
}

impl FromStr for Shape {
    type Err = ParseError;

    /// Accepts the canonical names and the spellings found in the thesis data
    /// (`jean`, `pant`, `pants`, `t-shirt`, `t_shirt`), case-insensitively.
    fn from_str(s: &str) -> Result<Shape, ParseError> {
        match s.to_ascii_lowercase().as_str() {
            "jeans" | "jean" | "pant" | "pants" => Ok(Shape::Jeans),
            "shirt" | "shirts" => Ok(Shape::Shirt),
            "sweater" | "sweaters" => Ok(Shape::Sweater),
            "towel" | "towels" => Ok(Shape::Towel),
            "tshirt" | "t-shirt" | "t_shirt" | "tshirts" | "t-shirts" => Ok(Shape::Tshirt),
            _ => Err(ParseError::Shape(s.to_string())),
        }
    }
}

/// A known configuration: the grasp segment (1..=10, thesis Fig. 6.4) the garment hangs from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(try_from = "u8", into = "u8")]
pub struct Configuration(u8);

impl Configuration {
    /// Number of known configurations per shape.
    pub const COUNT: usize = 10;

    /// `Some` for 1..=10.
    pub fn new(n: u8) -> Option<Configuration> {
        (1..=10).contains(&n).then_some(Configuration(n))
    }

    /// All ten configurations, in order.
    pub fn all() -> impl Iterator<Item = Configuration> {
        (1..=10).map(Configuration)
    }

    /// The number 1..=10.
    pub fn get(self) -> u8 {
        self.0
    }

    /// Zero-based index 0..10.
    pub fn index(self) -> usize {
        self.0 as usize - 1
    }
}

impl TryFrom<u8> for Configuration {
    type Error = ParseError;
    fn try_from(n: u8) -> Result<Self, ParseError> {
        Configuration::new(n).ok_or_else(|| ParseError::Configuration(n.to_string()))
    }
}

impl From<Configuration> for u8 {
    fn from(c: Configuration) -> u8 {
        c.0
    }
}

impl FromStr for Configuration {
    type Err = ParseError;
    fn from_str(s: &str) -> Result<Self, ParseError> {
        s.trim().parse::<u8>().ok().and_then(Configuration::new).ok_or_else(|| ParseError::Configuration(s.to_string()))
    }
}

impl fmt::Display for Configuration {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

/// The (shape, configuration) pair a strategy is for, written `towel/3`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct StrategyId {
    /// Garment shape.
    pub shape: Shape,
    /// Known configuration.
    pub configuration: Configuration,
}

impl StrategyId {
    /// All 50 pairs, shape-major.
    pub fn all() -> impl Iterator<Item = StrategyId> {
        Shape::ALL
            .into_iter()
            .flat_map(|shape| Configuration::all().map(move |configuration| StrategyId { shape, configuration }))
    }

    /// The 50-way class index `shape * 10 + (configuration - 1)`.
    pub fn class_index(self) -> usize {
        self.shape.index() * Configuration::COUNT + self.configuration.index()
    }

    /// Inverse of [`StrategyId::class_index`].
    pub fn from_class_index(i: usize) -> Option<StrategyId> {
        let shape = Shape::from_index(i / Configuration::COUNT)?;
        let configuration = Configuration::new((i % Configuration::COUNT) as u8 + 1)?;
        Some(StrategyId { shape, configuration })
    }
}

impl fmt::Display for StrategyId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.shape, self.configuration)
    }
}

impl FromStr for StrategyId {
    type Err = ParseError;
    fn from_str(s: &str) -> Result<Self, ParseError> {
        let (shape, n) = s.split_once('/').ok_or_else(|| ParseError::StrategyId(s.to_string()))?;
        Ok(StrategyId { shape: shape.parse()?, configuration: n.parse()? })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shape_aliases_and_order() {
        assert_eq!("jean".parse::<Shape>().unwrap(), Shape::Jeans);
        assert_eq!("T-Shirt".parse::<Shape>().unwrap(), Shape::Tshirt);
        assert!("sock".parse::<Shape>().is_err());
        let mut sorted = Shape::names();
        sorted.sort();
        assert_eq!(sorted, Shape::names(), "class order is alphabetical");
    }

    #[test]
    fn configuration_bounds() {
        assert!(Configuration::new(0).is_none());
        assert!(Configuration::new(11).is_none());
        assert_eq!(Configuration::all().count(), 10);
        assert!("11".parse::<Configuration>().is_err());
    }

    #[test]
    fn class_index_round_trip() {
        let all: Vec<_> = StrategyId::all().collect();
        assert_eq!(all.len(), 50);
        for (i, id) in all.iter().enumerate() {
            assert_eq!(id.class_index(), i);
            assert_eq!(StrategyId::from_class_index(i), Some(*id));
            assert_eq!(id.to_string().parse::<StrategyId>().unwrap(), *id);
        }
        assert_eq!(StrategyId::from_class_index(50), None);
    }
}
