//! Datasets are written in the perception crate's format, deterministically.

use drape_core::{Configuration, Shape};
use drape_perception::dataset::{Manifest, WeightClass};
use drape_robot::Workcell;
use drape_sim::SceneOptions;
use drape_sim::dataset::{GarnetOptions, KcnetOptions, garnet, kcnet};

fn quick_scene() -> SceneOptions {
    SceneOptions { settle_time: 1.0, drop_time: 0.8, ..SceneOptions::default() }
}

#[test]
fn kcnet_stills_load_as_a_manifest_with_16_bit_depth() {
    let dir = tempfile::tempdir().unwrap();
    let cell = Workcell::default_lab();
    let opts = KcnetOptions {
        shapes: vec![Shape::Towel],
        instances: vec![4],
        configurations: vec![Configuration::new(3).unwrap()],
        images_per_configuration: 3,
        settles_per_configuration: 1,
        sway: 0.1,
        scene: quick_scene(),
        threads: 1,
        ..KcnetOptions::default()
    };
    let summary = kcnet(dir.path(), &cell, &opts).unwrap();
    assert_eq!((summary.images, summary.simulations), (3, 1));
    let manifest = Manifest::load(dir.path()).unwrap();
    assert_eq!(manifest.records.len(), 3);
    let first = std::fs::read(dir.path().join(&manifest.records[0].image)).unwrap();
    for r in &manifest.records {
        assert_eq!(r.shape, Shape::Towel);
        assert_eq!(r.configuration, Configuration::new(3));
        assert_eq!(r.weight, Some(WeightClass::Light));
        let img = image::open(dir.path().join(&r.image)).unwrap();
        assert_eq!((img.width(), img.height()), (640, 480));
        assert!(matches!(img, image::DynamicImage::ImageLuma16(_)), "16-bit depth");
        let mask = image::open(dir.path().join(r.mask.as_ref().unwrap())).unwrap().to_luma8();
        assert!(mask.pixels().filter(|p| p.0[0] == 255).count() > 2000, "the garment is in view");
    }
    // The same seed writes the same bytes; images of one settle differ (sway, rotation, noise).
    let again = tempfile::tempdir().unwrap();
    kcnet(again.path(), &cell, &opts).unwrap();
    assert_eq!(std::fs::read(again.path().join(&manifest.records[0].image)).unwrap(), first);
    assert_ne!(std::fs::read(dir.path().join(&manifest.records[1].image)).unwrap(), first);
}

#[test]
fn garnet_videos_carry_frames_and_weights() {
    let dir = tempfile::tempdir().unwrap();
    let cell = Workcell::default_lab();
    let opts = GarnetOptions {
        shapes: vec![Shape::Towel],
        instances: vec![4],
        videos_per_instance: 1,
        frames: 3,
        scene: quick_scene(),
        threads: 1,
        ..GarnetOptions::default()
    };
    let summary = garnet(dir.path(), &cell, &opts).unwrap();
    assert_eq!(summary.images, 3);
    let manifest = Manifest::load(dir.path()).unwrap();
    let frames: Vec<_> = manifest.records.iter().map(|r| (r.video, r.frame)).collect();
    assert_eq!(frames, vec![(Some(0), Some(0)), (Some(0), Some(1)), (Some(0), Some(2))]);
    assert!(manifest.records.iter().all(|r| r.weight.is_some() && r.configuration.is_none()));
}

#[test]
fn bad_dataset_options_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let cell = Workcell::default_lab();
    let bad = KcnetOptions { instances: vec![7], ..KcnetOptions::default() };
    assert!(kcnet(dir.path(), &cell, &bad).unwrap_err().to_string().contains("instance 7"));
    let bad = KcnetOptions { images_per_configuration: 2, settles_per_configuration: 3, ..KcnetOptions::default() };
    assert!(kcnet(dir.path(), &cell, &bad).is_err());
    let bad = GarnetOptions { frames: 0, ..GarnetOptions::default() };
    assert!(garnet(dir.path(), &cell, &bad).is_err());
}
