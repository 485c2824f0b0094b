//! The dataset format shared by the simulator (which writes it) and the trainers (which read it).
//!
//! A dataset is a folder holding `manifest.csv` and the images it names (paths relative to the
//! folder). Depth images are 16-bit grayscale PNGs in millimetres (0 = no reading), 640x480 as an
//! Xtion gives them, or 8-bit PNGs as in the thesis's real data; masks are 8-bit PNGs, 255 where the
//! garment is. Columns:
//!
//! | column | meaning |
//! |---|---|
//! | `image` | depth image path |
//! | `mask` | garment mask path, or empty |
//! | `shape` | `jeans`, `shirt`, `sweater`, `towel`, `tshirt` |
//! | `instance` | garment instance 1..=4 (the cross-validation fold key) |
//! | `video` | video number within the instance for GarNet videos, empty for stills |
//! | `frame` | frame index within the video (0-based, 10 Hz), empty for stills |
//! | `configuration` | known configuration 1..=10, or empty |
//! | `weight` | `light`, `medium`, `heavy`, or empty |

use std::fs;
use std::io;
use std::path::{Path, PathBuf};

use drape_core::{Configuration, Shape};
use serde::{Deserialize, Serialize};

/// File name of the manifest inside a dataset folder.
pub const MANIFEST: &str = "manifest.csv";

/// The thesis's discretised garment weight classes (GarNet's second head).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum WeightClass {
    /// Light garments (towels, t-shirts).
    Light,
    /// Medium.
    Medium,
    /// Heavy (jeans, sweaters).
    Heavy,
}

impl WeightClass {
    /// All classes, in class order.
    pub const ALL: [WeightClass; 3] = [WeightClass::Light, WeightClass::Medium, WeightClass::Heavy];

    /// The lowercase name, as in manifests.
    pub fn name(self) -> &'static str {
        match self {
            WeightClass::Light => "light",
            WeightClass::Medium => "medium",
            WeightClass::Heavy => "heavy",
        }
    }

    /// The class index (0..3).
    pub fn index(self) -> usize {
        self as usize
    }
}

impl std::fmt::Display for WeightClass {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// One image of a dataset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Record {
    /// Depth image, relative to the dataset folder.
    pub image: PathBuf,
    /// Garment mask, relative to the dataset folder.
    #[serde(default)]
    pub mask: Option<PathBuf>,
    /// Garment shape.
    pub shape: Shape,
    /// Garment instance, 1..=4.
    pub instance: u8,
    /// Video number (GarNet videos).
    #[serde(default)]
    pub video: Option<u32>,
    /// Frame index in the video.
    #[serde(default)]
    pub frame: Option<u32>,
    /// Known configuration (KCNet stills).
    #[serde(default)]
    pub configuration: Option<Configuration>,
    /// Weight class.
    #[serde(default)]
    pub weight: Option<WeightClass>,
}

impl Record {
    /// A still image (KCNet), with no video, frame or weight.
    pub fn still(
        image: impl Into<PathBuf>,
        shape: Shape,
        instance: u8,
        configuration: Option<Configuration>,
    ) -> Record {
        Record {
            image: image.into(),
            mask: None,
            shape,
            instance,
            video: None,
            frame: None,
            configuration,
            weight: None,
        }
    }
}

impl Record {
    /// The (shape, configuration) pair, for records with a configuration.
    pub fn strategy_id(&self) -> Option<drape_core::StrategyId> {
        self.configuration.map(|configuration| drape_core::StrategyId { shape: self.shape, configuration })
    }
}

/// The frames of one GarNet video: its key and the indices of its records, in frame order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct VideoFrames {
    /// Garment shape.
    pub shape: Shape,
    /// Garment instance.
    pub instance: u8,
    /// Video number.
    pub video: u32,
    /// Indices into [`Manifest::records`], sorted by frame.
    pub records: Vec<usize>,
}

/// An error reading or writing a dataset.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// The manifest could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: io::Error,
    },
    /// A row of the manifest is malformed.
    #[error("{path}:{line}: {message}")]
    Row {
        /// The manifest.
        path: PathBuf,
        /// 1-based line in the file.
        line: u64,
        /// What is wrong.
        message: String,
    },
}

/// All records of a dataset.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Manifest {
    /// The records, in file order.
    pub records: Vec<Record>,
}

impl Manifest {
    /// Reads `DIR/manifest.csv`.
    pub fn load(dir: &Path) -> Result<Manifest, DatasetError> {
        let path = dir.join(MANIFEST);
        let text = fs::read_to_string(&path).map_err(|source| DatasetError::Io { path: path.clone(), source })?;
        let mut reader = csv::ReaderBuilder::new().trim(csv::Trim::All).from_reader(text.as_bytes());
        let mut records = Vec::new();
        for row in reader.deserialize::<Record>() {
            let record = row.map_err(|e| DatasetError::Row {
                path: path.clone(),
                line: e.position().map(|p| p.line()).unwrap_or(0),
                message: e.to_string(),
            })?;
            if !(1..=4).contains(&record.instance) {
                return Err(DatasetError::Row {
                    path: path.clone(),
                    line: records.len() as u64 + 2,
                    message: format!("instance {} is not in 1..=4", record.instance),
                });
            }
            records.push(record);
        }
        Ok(Manifest { records })
    }

    /// The garment instances present, sorted.
    pub fn instances(&self) -> Vec<u8> {
        let mut v: Vec<u8> = self.records.iter().map(|r| r.instance).collect();
        v.sort_unstable();
        v.dedup();
        v
    }

    /// The videos (records with a video number), ordered by shape, instance, video; frames in
    /// frame order (records without a frame index keep file order, after the indexed ones).
    pub fn videos(&self) -> Vec<VideoFrames> {
        let mut map: std::collections::BTreeMap<(Shape, u8, u32), Vec<usize>> = Default::default();
        for (i, r) in self.records.iter().enumerate() {
            if let Some(v) = r.video {
                map.entry((r.shape, r.instance, v)).or_default().push(i);
            }
        }
        map.into_iter()
            .map(|((shape, instance, video), mut records)| {
                records.sort_by_key(|&i| (self.records[i].frame.is_none(), self.records[i].frame));
                VideoFrames { shape, instance, video, records }
            })
            .collect()
    }

    /// A SHA-256 over the given records (their manifest fields) and the bytes of their image and
    /// mask files: the training data digest of a model card.
    pub fn digest(&self, dir: &Path, indices: &[usize]) -> Result<String, DatasetError> {
        let mut text = String::new();
        for &i in indices {
            let Some(r) = self.records.get(i) else { continue };
            let file_hash = |p: &Path| -> Result<String, DatasetError> {
                let path = dir.join(p);
                let bytes = fs::read(&path).map_err(|source| DatasetError::Io { path, source })?;
                Ok(drape_core::sha256_hex(&bytes))
            };
            let mask = match &r.mask {
                Some(m) => file_hash(m)?,
                None => String::new(),
            };
            text += &format!(
                "{}|{}|{}|{}|{:?}|{:?}|{:?}|{:?}|{}|{}\n",
                r.image.display(),
                r.mask.as_ref().map(|m| m.display().to_string()).unwrap_or_default(),
                r.shape,
                r.instance,
                r.video,
                r.frame,
                r.configuration.map(|c| c.get()),
                r.weight,
                file_hash(&r.image)?,
                mask
            );
        }
        Ok(drape_core::sha256_hex(text.as_bytes()))
    }

    /// Writes `DIR/manifest.csv` atomically.
    pub fn save(&self, dir: &Path) -> Result<(), DatasetError> {
        let path = dir.join(MANIFEST);
        let mut writer = csv::Writer::from_writer(Vec::new());
        for r in &self.records {
            writer.serialize(r).map_err(|e| DatasetError::Io { path: path.clone(), source: io::Error::other(e) })?;
        }
        let bytes = writer
            .into_inner()
            .map_err(|e| DatasetError::Io { path: path.clone(), source: io::Error::other(e.to_string()) })?;
        drape_core::write_atomic(&path, &bytes).map_err(|source| DatasetError::Io { path, source })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_with_empty_cells() {
        let dir = tempfile::tempdir().unwrap();
        let mut m = Manifest::default();
        m.records.push(Record::still("a.png", Shape::Towel, 2, Configuration::new(7)));
        m.records.push(Record {
            image: "v/0001.png".into(),
            mask: Some("v/0001_mask.png".into()),
            shape: Shape::Jeans,
            instance: 4,
            video: Some(3),
            frame: Some(59),
            configuration: None,
            weight: Some(WeightClass::Heavy),
        });
        m.save(dir.path()).unwrap();
        let text = fs::read_to_string(dir.path().join(MANIFEST)).unwrap();
        assert!(text.starts_with("image,mask,shape,instance,video,frame,configuration,weight\n"), "{text}");
        assert_eq!(Manifest::load(dir.path()).unwrap(), m);
    }

    #[test]
    fn videos_instances_and_digest() {
        let dir = tempfile::tempdir().unwrap();
        let mut m = Manifest::default();
        for (i, (inst, video, frame)) in [(2, 1, 1), (1, 1, 0), (2, 1, 0), (1, 2, 0)].into_iter().enumerate() {
            let name = format!("f{i}.png");
            fs::write(dir.path().join(&name), [i as u8]).unwrap();
            m.records.push(Record {
                image: name.into(),
                mask: None,
                shape: Shape::Shirt,
                instance: inst,
                video: Some(video),
                frame: Some(frame),
                configuration: None,
                weight: None,
            });
        }
        assert_eq!(m.instances(), vec![1, 2]);
        let v = m.videos();
        assert_eq!(v.len(), 3);
        assert_eq!((v[2].instance, v[2].video, v[2].records.clone()), (2, 1, vec![2, 0]));
        let d = m.digest(dir.path(), &[0, 1]).unwrap();
        assert_eq!(d, m.digest(dir.path(), &[0, 1]).unwrap());
        assert_ne!(d, m.digest(dir.path(), &[0, 2]).unwrap());
        fs::write(dir.path().join("f0.png"), [9u8]).unwrap();
        assert_ne!(d, m.digest(dir.path(), &[0, 1]).unwrap(), "image bytes are part of the digest");
        fs::remove_file(dir.path().join("f1.png")).unwrap();
        assert!(m.digest(dir.path(), &[1]).unwrap_err().to_string().contains("f1.png"));
    }

    #[test]
    fn bad_rows_name_the_line() {
        let dir = tempfile::tempdir().unwrap();
        fs::write(
            dir.path().join(MANIFEST),
            "image,mask,shape,instance,video,frame,configuration,weight\na.png,,towel,1,,,3,\nb.png,,sock,1,,,3,\n",
        )
        .unwrap();
        let err = Manifest::load(dir.path()).unwrap_err().to_string();
        assert!(err.contains(":3:"), "{err}");
        fs::write(
            dir.path().join(MANIFEST),
            "image,mask,shape,instance,video,frame,configuration,weight\na.png,,towel,1,,,11,\n",
        )
        .unwrap();
        assert!(Manifest::load(dir.path()).is_err());
    }
}
