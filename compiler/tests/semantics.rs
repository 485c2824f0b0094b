//! What strategies mean: the checked IR's numbers, and which rules fire where.

use drape_compiler::ir::{Action, Correction, Orientation, TableEdge};
use drape_compiler::{MemoryLoader, Options, Report, check, check_with};
use drape_core::Arm;
use drape_grammar::diagnostics::{Code, Data};

const PRELUDE: &str = "pose lift = (55 cm, 1 cm, 40 cm) pointing down
home left = (75 cm, 60 cm, 5 cm) pointing down
home right = (75 cm, -60 cm, 5 cm) pointing down
";

/// Both arms holding at (0.55, +-0.30, 0.30) after these two lines.
const TWO: &str = "    grasp left at right + (0, 10 cm, -40 cm) pointing right
    move left to (55 cm, 30 cm, 30 cm), right to (55 cm, -30 cm, 30 cm)
";

const LAY: &str = "    slide onto table.near_edge + (6 cm, 0, 2 cm)
    release both
";

fn run(files: &[(&str, &str)]) -> Report {
    run_with(files, &Options::default())
}

fn run_with(files: &[(&str, &str)], options: &Options) -> Report {
    let mut m = MemoryLoader::new();
    for (p, t) in files {
        m.insert(format!("lib/{p}"), *t);
    }
    check_with(&m, &["lib".into()], options)
}

fn strategy(body: &str) -> Report {
    run(&[("towel/3.drape", &format!("{PRELUDE}\nstrategy towel/3 {{\n{body}}}\n"))])
}

fn codes(r: &Report) -> Vec<Code> {
    r.diagnostics.iter().map(|d| d.code).collect()
}

fn close(a: [f64; 3], b: [f64; 3]) -> bool {
    a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-9)
}

#[test]
fn a_clean_strategy_has_an_ir_in_si_and_base() {
    let r = strategy(&format!("    start right holds at lift\n{TWO}{LAY}"));
    assert!(r.diagnostics.is_empty(), "{:?}", r.diagnostics);
    let s = &r.strategies[0];
    assert_eq!(s.id.to_string(), "towel/3");
    assert_eq!(s.start.holder, Arm::Right);
    assert!(close(s.start.poses.right.position, [0.55, 0.01, 0.40]));
    assert!(close(s.start.poses.left.position, [0.75, 0.60, 0.05]), "the free arm starts at its home");
    assert_eq!(s.start.poses.right.orientation, Orientation::Axis { axis: [0.0, 0.0, -1.0] });
    let Action::Grasp(g) = &s.steps[0].action else { panic!() };
    assert!(close(g.target.position, [0.55, 0.11, 0.0]), "{:?}", g.target.position);
    assert_eq!(g.target.orientation, Orientation::Axis { axis: [0.0, -1.0, 0.0] });
    assert!(s.steps[0].after.left.holding && s.steps[0].after.right.holding);
    let Action::Move(m) = &s.steps[1].action else { panic!() };
    assert_eq!(m.motions.len(), 2);
    assert_eq!(m.motions[0].target.orientation, Orientation::Axis { axis: [0.0, -1.0, 0.0] }, "kept from the grasp");
    let Action::Slide(sl) = &s.steps[2].action else { panic!() };
    assert_eq!(sl.edge, TableEdge::Near);
    // The table's near edge is at x = 0.70 - 0.45 = 0.25 m, its top at z = -0.235 m.
    assert!(close(sl.paths.left.end, [0.31, 0.30, -0.215]), "{:?}", sl.paths.left.end);
    assert!(close(sl.paths.right.end, [0.31, -0.30, -0.215]));
    // Default advance: the height the midpoint descends (0.30 + 0.215 m), at the start height.
    assert!((sl.advance - 0.515).abs() < 1e-9);
    assert!(close(sl.paths.left.over, [0.31 + 0.515, 0.30, 0.30]));
    let Action::Release { arms } = &s.steps[3].action else { panic!() };
    assert_eq!(arms, &[Arm::Left, Arm::Right]);
    assert!(!s.steps[3].after.left.holding && !s.steps[3].after.right.holding);
}

#[test]
fn a_slide_with_an_orientation_turns_the_grippers_on_the_way_down() {
    let turning = "    slide onto table.near_edge + (6 cm, 0, 2 cm) pointing down at 10 cm/s\n    release both\n";
    let r = strategy(&format!("    start right holds at lift\n{TWO}{turning}"));
    assert!(!r.has_errors(), "{:?}", r.diagnostics);
    let s = &r.strategies[0];
    let Action::Slide(sl) = &s.steps[2].action else { panic!() };
    let side = Orientation::Axis { axis: [0.0, -1.0, 0.0] };
    assert_eq!(sl.start_orientation.left, side, "what the grippers had before the slide");
    let down = Orientation::Axis { axis: [0.0, 0.0, -1.0] };
    assert_eq!(sl.turn, Some(down));
    assert_eq!(s.steps[2].after.left.pose.orientation, down, "kept after the slide");
    assert_eq!(s.steps[2].after.right.pose.orientation, down);
    // Halfway down, the approach axis is halfway between.
    let Orientation::Axis { axis } = side.towards(&down, 0.5) else { panic!() };
    let h = std::f64::consts::FRAC_1_SQRT_2;
    assert!(close(axis, [0.0, -h, -h]), "{axis:?}");
    // Without one, the slide keeps them.
    let r = strategy(&format!("    start right holds at lift\n{TWO}{LAY}"));
    let Action::Slide(sl) = &r.strategies[0].steps[2].action else { panic!() };
    assert_eq!(sl.turn, None);
    assert_eq!(r.strategies[0].steps[2].after.left.pose.orientation, side);
    // Twice is one clause too many.
    let twice = "    slide onto table.near_edge + (6 cm, 0, 2 cm) pointing down pointing up\n    release both\n";
    let r = strategy(&format!("    start right holds at lift\n{TWO}{twice}"));
    assert!(r.has_errors());
}

#[test]
fn fixed_orientations_turn_by_the_shortest_rotation() {
    // Pointing down (yaw 0) to pointing down turned 90 degrees about z: halfway is 45 degrees.
    let a = Orientation::Fixed { quaternion: [1.0, 0.0, 0.0, 0.0] };
    let h = std::f64::consts::FRAC_1_SQRT_2;
    let b = Orientation::Fixed { quaternion: [h, h, 0.0, 0.0] };
    let Orientation::Fixed { quaternion: q } = a.towards(&b, 0.5) else { panic!() };
    let c = (std::f64::consts::PI / 8.0).cos();
    let s8 = (std::f64::consts::PI / 8.0).sin();
    assert!(q.iter().zip([c, s8, 0.0, 0.0]).all(|(x, y)| (x - y).abs() < 1e-9), "{q:?}");
    assert_eq!(a.towards(&b, 0.0), a);
    assert_eq!(a.towards(&b, 1.0), b);
    // From an axis to a fixed orientation: the axis turns, the fixed one holds at the end.
    let side = Orientation::Axis { axis: [0.0, -1.0, 0.0] };
    assert!(matches!(side.towards(&a, 0.5), Orientation::Axis { .. }));
    assert_eq!(side.towards(&a, 1.0), a);
    assert_eq!(Orientation::Free.towards(&side, 0.1), side);
}

#[test]
fn units_frames_and_clauses() {
    let body = format!(
        "    start right holds at (0.5 m, -20 mm, 400 mm) in base, left at (0, 30 cm, 10 cm) in table pointing down yaw 90 deg
    grasp left at right + (0, 10 cm, -40 cm) rpy (180 deg, 0, 0)
        approach from (0, 1, 1) by 10 cm
        retreat up by 5 cm
        fine_tune search 10 cm max (3 cm, 3 cm, 30 cm) offset (0, 0, -1 cm)
    move left to (55 cm, 30 cm, 30 cm), right to (55 cm, -30 cm, 30 cm) at 20 cm/s
    wait 500 ms
    stretch by 10 cm along -y at 5 cm/s
{LAY}"
    );
    let r = run(&[(
        "towel/3.drape",
        &format!("{PRELUDE}garment towel {{ max_stretch 1 m }}\nstrategy towel/3 {{\n{body}}}\n"),
    )]);
    assert!(r.diagnostics.is_empty(), "{:?}", r.diagnostics);
    let s = &r.strategies[0];
    assert!(close(s.start.poses.right.position, [0.5, -0.02, 0.4]));
    // In the table frame: the top's centre is (0.70, 0, -0.235).
    assert!(close(s.start.poses.left.position, [0.70, 0.30, -0.135]));
    let Orientation::Fixed { quaternion } = s.start.poses.left.orientation else { panic!() };
    // Pointing down, turned a quarter about the down axis.
    let h = std::f64::consts::FRAC_1_SQRT_2;
    assert!(quaternion.iter().zip([h, -h, 0.0, 0.0]).all(|(a, b)| (a - b).abs() < 1e-9), "{quaternion:?}");
    let Action::Grasp(g) = &s.steps[0].action else { panic!() };
    assert_eq!(g.target.orientation, Orientation::Fixed { quaternion: [1.0, 0.0, 0.0, 6.123233995736766e-17] });
    let a = g.approach.as_ref().unwrap();
    assert!(close(a.from, [0.0, h, h]) && (a.distance - 0.1).abs() < 1e-12);
    assert!(close(a.pre_grasp, [0.5, 0.08 + 0.1 * h, 0.0 + 0.1 * h]));
    let rt = g.retreat.as_ref().unwrap();
    assert!(close(rt.end, [0.5, 0.08, 0.05]));
    let f = g.fine_tune.as_ref().unwrap();
    assert_eq!(f.search, Correction::Sphere { radius: 0.1 });
    assert_eq!(f.feature, drape_compiler::ir::Feature::Nearest);
    assert_eq!(f.max_correction, Correction::Box { half_extents: [0.03, 0.03, 0.3] });
    assert!(close(f.offset, [0.0, 0.0, -0.01]));
    let Action::Move(m) = &s.steps[1].action else { panic!() };
    assert_eq!(m.speed, Some(0.2));
    assert_eq!(s.steps[2].action, Action::Wait { seconds: 0.5 });
    let Action::Stretch(st) = &s.steps[3].action else { panic!() };
    // The axis is a line: the sign of `-y` does not change who moves where.
    assert!((st.from_separation - 0.6).abs() < 1e-12 && (st.to_separation - 0.7).abs() < 1e-12);
    assert!(close(st.motion.left.end, [0.55, 0.35, 0.30]) && close(st.motion.right.end, [0.55, -0.35, 0.30]));
    assert_eq!(st.speed, Some(0.05));
}

#[test]
fn named_tunes_consts_and_overrides() {
    let module = format!(
        "{PRELUDE}const reach = 8 cm\nconst down_quarter = pointing down yaw 90 deg\nconst d = -x\ntune nearest = search 10 cm max 5 cm offset (0, 0, 1 cm)\n"
    );
    let s = format!(
        "use common::{{lift, reach, down_quarter, d, nearest}}\n\nstrategy towel/3 {{\n    start right holds at lift\n    grasp left at right + (0, -reach, -40 cm) oriented down_quarter approach from d by reach fine_tune nearest max 3 cm\n{}{LAY}}}\n",
        &TWO[TWO.find("    move").unwrap()..]
    );
    let r = run(&[("common.drape", &module), ("towel/3.drape", &s)]);
    assert!(r.diagnostics.is_empty(), "{:?}", r.diagnostics);
    let Action::Grasp(g) = &r.strategies[0].steps[0].action else { panic!() };
    assert!(close(g.target.position, [0.55, -0.07, 0.0]));
    let a = g.approach.as_ref().unwrap();
    assert!(close(a.from, [-1.0, 0.0, 0.0]));
    let f = g.fine_tune.as_ref().unwrap();
    assert_eq!((f.search, f.max_correction), (Correction::Sphere { radius: 0.1 }, Correction::Sphere { radius: 0.03 }));
    assert!(close(f.offset, [0.0, 0.0, 0.01]));
}

#[test]
fn routines_expand_with_their_call_sites() {
    let module = format!(
        "{PRELUDE}/// Lay down.\nroutine lay {{\n    slide over table.near_edge onto table.near_edge + (6 cm, 0, 2 cm) advance 40 cm\n    release both\n    move both to home\n}}\n"
    );
    let s = format!(
        "use common::{{lift, lay}}\n\nstrategy towel/3 {{\n    start right holds at lift\n{TWO}    do lay\n}}\n"
    );
    let r = run(&[("common.drape", &module), ("towel/3.drape", &s)]);
    assert!(r.diagnostics.is_empty(), "{:?}", r.diagnostics);
    let st = &r.strategies[0];
    assert_eq!(st.steps.len(), 5);
    let common = r.sources.iter().find(|(_, f)| f.name().ends_with("common.drape")).unwrap().0;
    let towel = r.sources.iter().find(|(_, f)| f.name().ends_with("3.drape")).unwrap().0;
    assert_eq!(st.steps[2].source.file, common, "a routine's step points at the routine");
    assert_eq!(st.steps[2].called_from.len(), 1);
    assert_eq!(st.steps[2].called_from[0].file, towel);
    let Action::Slide(sl) = &st.steps[2].action else { panic!() };
    assert!((sl.advance - 0.4).abs() < 1e-12);
    let Action::Move(m) = &st.steps[4].action else { panic!() };
    assert!(
        close(m.motions[0].target.position, [0.75, 0.60, 0.05])
            && close(m.motions[1].target.position, [0.75, -0.60, 0.05])
    );
    assert!(st.steps[1].called_from.is_empty());
}

#[test]
fn gripper_rules_inside_routines_point_at_the_call() {
    let module = format!("{PRELUDE}routine drop {{\n    release right\n}}\n");
    let s = "use common::{lift, drop}\n\nstrategy towel/3 {\n    start right holds at lift\n    do drop\n}\n";
    let r = run(&[("common.drape", &module), ("towel/3.drape", s)]);
    assert_eq!(codes(&r), [Code::GarmentDropped]);
    let d = &r.diagnostics[0];
    let towel = r.sources.iter().find(|(_, f)| f.name().ends_with("3.drape")).unwrap().0;
    assert!(d.secondary.iter().any(|l| l.file == towel), "the call site is a secondary label");
    assert!(r.strategies.is_empty());
}

#[test]
fn state_rules() {
    let r = strategy("    start right holds at lift\n    release right\n");
    assert_eq!(codes(&r), [Code::GarmentDropped]);
    let r = strategy(&format!("    start right holds at lift\n{TWO}"));
    assert_eq!(codes(&r), [Code::EndsHolding, Code::EndsHolding]);
    let r = strategy(&format!("    start right holds at lift\n    grasp right at lift\n{TWO}{LAY}"));
    assert_eq!(codes(&r), [Code::GraspWhileHolding]);
    let r = strategy(&format!("    start right holds at lift\n    release left\n{TWO}{LAY}"));
    assert_eq!(codes(&r), [Code::ReleaseWhileOpen]);
    let r = strategy(&format!("    start right holds at lift\n    slide onto table\n{TWO}{LAY}"));
    assert_eq!(codes(&r), [Code::NeedsBothHolding]);
    let r = strategy(&format!("{TWO}{LAY}"));
    assert_eq!(codes(&r), [Code::MissingStart]);
    // Releasing one arm while the other holds is fine anywhere; the last release must be low.
    let r = strategy(&format!(
        "    start right holds at lift\n{TWO}    release right\n    move left to (60 cm, 20 cm, -20 cm)\n    release left\n"
    ));
    assert!(r.diagnostics.is_empty(), "{:?}", r.diagnostics);
    // 5 cm above the top is on the table; 6 cm is not.
    let at = |z: &str| {
        strategy(&format!("    start right holds at lift\n    move right to (60 cm, 0, {z})\n    release right\n"))
    };
    assert!(at("-18.5 cm").diagnostics.is_empty());
    let high = at("-17.4 cm");
    assert_eq!(codes(&high), [Code::GarmentDropped]);
    // Typed: 6.1 cm above the 23.5 cm table top, over it, against the default 5 cm.
    match &high.diagnostics[0].data {
        Some(Data::GarmentDropped { arm, at_mm, over_table, height_mm, release_height_mm }) => {
            assert_eq!(*arm, Arm::Right);
            assert!((at_mm[2] + 174.0).abs() < 1e-6 && *over_table, "{high:?}");
            assert!((height_mm - 61.0).abs() < 1e-6 && (release_height_mm - 50.0).abs() < 1e-6, "{high:?}");
        }
        other => panic!("E0306 carries where the garment is let go, not {other:?}"),
    }
}

#[test]
fn stretch_rules() {
    let garment = "garment towel {\n    max_stretch 80 cm\n}\n";
    let body = |stretch: &str| {
        run(&[(
            "towel/3.drape",
            &format!(
                "{PRELUDE}{garment}\nstrategy towel/3 {{\n    start right holds at lift\n{TWO}    {stretch}\n{LAY}}}\n"
            ),
        )])
    };
    assert!(body("stretch to 70 cm along y").diagnostics.is_empty());
    let over = body("stretch to 90 cm along y");
    assert_eq!(codes(&over), [Code::OverStretch]);
    // The figures behind the message, typed: 90 cm apart against the towel's 80 cm.
    match &over.diagnostics[0].data {
        Some(Data::GripperSeparation { separation_mm, limit_mm }) => {
            assert!((separation_mm - 900.0).abs() < 1e-6 && (limit_mm - 800.0).abs() < 1e-6, "{over:?}")
        }
        other => panic!("E0310 carries the separation and its limit, not {other:?}"),
    }
    assert_eq!(codes(&body("stretch to 50 cm along y")), [Code::StretchInward]);
    assert_eq!(codes(&body("stretch to 70 cm along x")), [Code::StretchAmbiguous]);
    assert_eq!(codes(&body("stretch by 0 cm along y")), [Code::InvalidValue]);
    // The distance counts in 3-D: 60 cm along y and 60 cm in z is 85 cm.
    assert_eq!(codes(&body("move left to left + (0, 0, 60 cm)")), [Code::OverStretch]);
    // Without a garment block, a warning.
    let r = strategy(&format!("    start right holds at lift\n{TWO}    stretch to 70 cm along y\n{LAY}"));
    assert_eq!(codes(&r), [Code::UncheckedStretch]);
    assert_eq!(r.strategies.len(), 1, "warnings do not block the IR");
}

#[test]
fn move_rules() {
    let r = strategy(&format!("    start right holds at lift\n{TWO}    move both to lift\n{LAY}"));
    assert_eq!(codes(&r), [Code::ArmConflict]);
    let r = strategy(&format!(
        "    start right holds at lift\n{TWO}    move left by (0, 0, 1 cm), both by (0, 0, 1 cm)\n{LAY}"
    ));
    assert_eq!(codes(&r), [Code::ArmConflict]);
    let r = strategy(&format!(
        "    start right holds at lift\n{TWO}    move both by (0, 0, 10 cm)\n    move both by (0, 0, -10 cm)\n{LAY}"
    ));
    assert!(r.diagnostics.is_empty(), "{:?}", r.diagnostics);
}

#[test]
fn names_and_types() {
    let r = strategy(&format!("    start right holds at lfit\n{TWO}{LAY}"));
    assert_eq!(codes(&r), [Code::UnknownName]);
    assert_eq!(r.diagnostics[0].help.as_deref(), Some("did you mean `lift`?"));
    let r = run(&[(
        "a.drape",
        "const a = 8\nconst b = 8 km\nconst c = 1e400 m\nconst d = (1 cm, 2 cm)\npose p = (1 cm, 0, 0) quat (0, 0, 0, 0)\n",
    )]);
    assert_eq!(
        codes(&r),
        [Code::MissingUnit, Code::UnknownUnit, Code::InvalidNumber, Code::TypeMismatch, Code::InvalidValue]
    );
    let r = run(&[("a.drape", "const s = 5 cm/s\nconst v = s\ntune t = search s\n")]);
    assert_eq!(codes(&r), [Code::UnitMismatch]);
    let r = run(&[("a.drape", "const a = b\nconst b = a\n")]);
    assert!(codes(&r).iter().all(|c| *c == Code::RecursiveDefinition) && !r.diagnostics.is_empty());
    let r = run(&[("a.drape", "pose p = (0, 0, 0) quat (0.5, 0, 0, 0.5)\n")]);
    assert_eq!(codes(&r), [Code::QuaternionNotNormalised]);
}

#[test]
fn library_rules() {
    let s = format!("{PRELUDE}\nstrategy towel/3 {{\n    start right holds at lift\n{TWO}{LAY}}}\n");
    let r = run(&[("towel/3.drape", &s), ("towel/3b.drape", &s)]);
    assert_eq!(codes(&r).iter().filter(|c| **c == Code::DuplicateStrategy).count(), 1);
    assert!(r.strategies.is_empty(), "an ambiguous pair has no IR");
    let r = run(&[("towel/4.drape", &s)]);
    assert_eq!(codes(&r), [Code::StrategyPathMismatch]);
    let r = run_with(&[("towel/3.drape", &s)], &Options { require_complete: true, ..Options::default() });
    assert_eq!(codes(&r), [Code::MissingStrategies]);
    assert!(r.diagnostics[0].message.contains("49 of the 50"));
    assert!(!r.diagnostics[0].message.contains("towel/3,"));
}

#[test]
fn imports_search_parent_folders_up_to_the_root() {
    let common = format!("{PRELUDE}const reach = 8 cm\n");
    let s = format!("use common::{{lift}}\n\nstrategy towel/3 {{\n    start right holds at lift\n{TWO}{LAY}}}\n");
    let r = run(&[("common.drape", &common), ("towel/deep/3.drape", &s)]);
    assert!(r.diagnostics.is_empty(), "found two folders up; {:?}", r.diagnostics);
    // Not above the root.
    let mut m = MemoryLoader::new();
    m.insert("lib/common.drape", common.as_str()).insert("lib/towel/3.drape", s.as_str());
    let r = check_with(&m, &["lib/towel".into()], &Options::default());
    assert_eq!(codes(&r), [Code::ModuleNotFound]);
    // A nested module path.
    let r =
        run(&[("shared/common.drape", &common), ("towel/3.drape", &s.replace("use common::", "use shared::common::"))]);
    assert!(r.diagnostics.is_empty(), "{:?}", r.diagnostics);
}

#[test]
fn bad_files_are_diagnostics_and_missing_paths_are_io_problems() {
    let r = run(&[("a.drape", "strategy towel/3 {\n\u{0}\n}")]);
    assert_eq!(codes(&r), [Code::NotText]);
    let mut m = MemoryLoader::new();
    m.insert("lib/a.drape", b"\xff\xfe\xfd".to_vec());
    let r = check_with(&m, &["lib".into(), "nowhere".into()], &Options::default());
    assert_eq!(codes(&r), [Code::NotText]);
    assert_eq!(r.io_problems.len(), 1);
    let r = run(&[("a.drape", "strategy towel/3 {\n    start right holds")]);
    assert_eq!(codes(&r), [Code::SyntaxError]);
}

#[test]
fn file_system_roots_and_workcells() {
    let dir = tempfile::tempdir().unwrap();
    let lib = dir.path().join("lib");
    std::fs::create_dir_all(lib.join("towel")).unwrap();
    std::fs::write(lib.join("common.drape"), PRELUDE).unwrap();
    let s = format!("use common::{{lift}}\n\nstrategy towel/3 {{\n    start right holds at lift\n{TWO}{LAY}}}\n");
    std::fs::write(lib.join("towel/3.drape"), &s).unwrap();
    // A file on its own: without a workcell.ron above it, `common` is out of reach.
    let r = check(&[lib.join("towel/3.drape")], &Options::default());
    assert_eq!(codes(&r), [Code::ModuleNotFound]);
    // With one, the folder holding it is the library root, and its table is used: a table 10 cm
    // higher puts the slide's end 10 cm higher.
    let ron = drape_robot::workcell::DEFAULT_WORKCELL_RON
        .replace("top_center: (0.70, 0.0, -0.235)", "top_center: (0.70, 0.0, -0.135)");
    std::fs::write(lib.join("workcell.ron"), ron).unwrap();
    let r = check(&[lib.join("towel/3.drape")], &Options::default());
    assert!(r.diagnostics.is_empty(), "{:?}", r.diagnostics);
    let Action::Slide(sl) = &r.strategies[0].steps[2].action else { panic!() };
    assert!((sl.paths.left.end[2] + 0.115).abs() < 1e-9);
    let r = check(&[dir.path().join("missing")], &Options::default());
    assert_eq!(r.io_problems.len(), 1);
}

#[test]
fn the_example_library_passes() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../strategies");
    let r = check(std::slice::from_ref(&root), &Options::default());
    assert!(r.diagnostics.is_empty(), "{:?}", r.diagnostics);
    let mut ids: Vec<String> = r.strategies.iter().map(|s| s.id.to_string()).collect();
    ids.sort();
    // Every strategy file of the library passes.
    let mut files: Vec<String> = drape_core::StrategyId::all()
        .filter(|id| root.join(format!("{}/{}.drape", id.shape, id.configuration)).exists())
        .map(|id| id.to_string())
        .collect();
    files.sort();
    assert_eq!(ids, files);
    assert!(ids.len() >= 5, "{ids:?}");
    // Together they use every primitive.
    let mut seen = std::collections::BTreeSet::new();
    for s in &r.strategies {
        for step in &s.steps {
            let kind = match &step.action {
                Action::Grasp(g) => {
                    if g.approach.is_some() {
                        seen.insert("approach");
                    }
                    if g.retreat.is_some() {
                        seen.insert("retreat");
                    }
                    if g.fine_tune.is_some() {
                        seen.insert("fine_tune");
                    }
                    "grasp"
                }
                Action::Release { .. } => "release",
                Action::Stretch(_) => "stretch",
                Action::Slide(_) => "slide",
                Action::Move(m) => {
                    if m.motions.iter().any(|a| !a.via.is_empty()) {
                        seen.insert("via");
                    }
                    "move"
                }
                Action::Wait { .. } => "wait",
            };
            seen.insert(kind);
            if !step.called_from.is_empty() {
                seen.insert("do");
            }
        }
        assert!(!s.docs.is_empty(), "{} has docs", s.id);
    }
    // Everything but `via` (the grammar and semantics tests have it): one routine flattens all.
    let expected = ["approach", "do", "fine_tune", "grasp", "move", "release", "retreat", "slide", "stretch", "wait"];
    assert_eq!(seen, expected.into_iter().collect(), "{seen:?}");
    // Every point a gripper is sent to lies inside Baxter's comfortable workspace
    // (x 0.3..0.96 m, |y| < 0.7 m, z -0.22..0.75 m; the garment is presented 70 cm up, clear of
    // the table, and the lay-down starts 95 cm out, tilted forward): targets, pre-grasp and
    // retreat points, waypoints, and the slide's corners.
    for s in &r.strategies {
        let mut points = vec![s.start.poses.left.position, s.start.poses.right.position];
        for step in &s.steps {
            points.extend([step.after.left.pose.position, step.after.right.pose.position]);
            match &step.action {
                Action::Grasp(g) => {
                    points.push(g.target.position);
                    points.extend(g.approach.iter().map(|a| a.pre_grasp));
                    points.extend(g.retreat.iter().map(|r| r.end));
                }
                Action::Move(m) => points.extend(m.motions.iter().flat_map(|a| a.via.iter().map(|v| v.position))),
                Action::Slide(sl) => points.extend([sl.paths.left.over, sl.paths.right.over]),
                _ => {}
            }
        }
        for [x, y, z] in points {
            assert!(
                (0.3..=0.96).contains(&x) && y.abs() < 0.7 && (-0.22..=0.75).contains(&z),
                "{}: {:?}",
                s.id,
                [x, y, z]
            );
        }
    }
}

#[test]
fn a_garment_that_lies_on_the_table_from_higher_up_may_be_let_go_there() {
    // The thesis authors let go 8.6-9.3 cm above the table, the garment lying on it.
    let body = "    start right holds at lift\n    move right to (60 cm, -10 cm, -14.5 cm)\n    release right\n";
    let text = format!("{PRELUDE}\nstrategy towel/3 {{\n{body}}}\n");
    let dropped = run(&[("towel/3.drape", &text)]);
    assert_eq!(codes(&dropped), vec![Code::GarmentDropped], "9 cm up, the default 5 cm rule");
    assert!(dropped.strategies.is_empty());
    assert_eq!(dropped.with_errors.len(), 1, "lowered whole, for the kinematic checks");
    let declared =
        format!("{PRELUDE}\ngarment towel {{\n    release_height 10 cm\n}}\n\nstrategy towel/3 {{\n{body}}}\n");
    let r = run(&[("towel/3.drape", &declared)]);
    assert!(r.diagnostics.is_empty(), "{:?}", r.diagnostics);
    assert_eq!(r.strategies.len(), 1);
    let misspelt = declared.replace("release_height", "release_hight");
    let r = run(&[("towel/3.drape", &misspelt)]);
    let unknown = r.diagnostics.iter().find(|d| d.code == Code::UnknownName).expect("an unknown field");
    assert_eq!(unknown.help.as_deref(), Some("did you mean `release_height`?"));
}
