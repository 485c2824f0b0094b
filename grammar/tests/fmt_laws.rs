//! The formatter's laws: `fmt(fmt(x)) == fmt(x)`, `parse(fmt(x)) == parse(x)` ignoring spans, and
//! every comment kept in order — on generated syntax trees (printed, then commented at random),
//! on every `.drape` file of the repository and the UI tests, and on hand-written layouts.

use std::path::{Path, PathBuf};

use drape_grammar::ast::*;
use drape_grammar::comments::comments;
use drape_grammar::{Node, Span, format, format_file, parse};
use proptest::prelude::*;

fn check_laws(text: &str) -> Result<(), String> {
    let Ok(tree) = parse(text) else { return Ok(()) };
    let once = format(text).map_err(|e| format!("format failed: {e}"))?;
    let reparsed = parse(&once).map_err(|e| format!("formatted text does not parse: {e}\n{once}"))?;
    if reparsed != tree {
        return Err(format!("parse(fmt(x)) != parse(x)\n--- input\n{text}\n--- formatted\n{once}"));
    }
    let twice = format(&once).map_err(|e| format!("{e}"))?;
    if twice != once {
        return Err(format!("fmt(fmt(x)) != fmt(x)\n--- once\n{once}\n--- twice\n{twice}"));
    }
    let before: Vec<String> = comments(text).into_iter().map(|c| c.text).collect();
    let after: Vec<String> = comments(&once).into_iter().map(|c| c.text).collect();
    if before != after {
        return Err(format!("comments changed: {before:?} -> {after:?}\n--- input\n{text}\n--- formatted\n{once}"));
    }
    Ok(())
}

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn drape_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let p = e.path();
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with('.') || name == "target" {
            continue;
        }
        if p.is_dir() {
            drape_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "drape") {
            out.push(p);
        }
    }
}

#[test]
fn laws_hold_for_every_file_in_the_repository_and_the_ui_tests() {
    let mut files = Vec::new();
    drape_files(&repo_root(), &mut files);
    assert!(files.len() >= 20, "expected the strategies and UI tests, found {}", files.len());
    let mut parsed = 0;
    for f in &files {
        let Ok(text) = std::fs::read_to_string(f) else { continue };
        if parse(&text).is_ok() {
            parsed += 1;
        }
        check_laws(&text).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
    }
    assert!(parsed >= 20, "only {parsed} files parsed");
}

#[test]
fn the_example_strategies_are_formatted() {
    let mut files = Vec::new();
    drape_files(&repo_root().join("strategies"), &mut files);
    for f in files {
        let text = std::fs::read_to_string(&f).unwrap();
        assert_eq!(format(&text).unwrap(), text, "{} is not formatted: run `drape fmt strategies`", f.display());
    }
}

#[test]
fn comments_in_awkward_places() {
    let cases = [
        "// top\n//! docs\n// after docs\nuse a::{b} // trailing\n// end\n",
        "pose p = (1 cm, // inside\n    2 cm, 3 cm) // after\n",
        "strategy towel/3 // header\n{ // open\n    // first\n    start right holds at lift // holder\n\n\n    // before grasp\n    grasp left at p // head\n        // own line between clauses\n        approach from -x by 8 cm // c1\n        fine_tune nearest // c2\n    // last\n} // close\n// eof",
        "routine r {\n    move left to p, // after comma\n        right to q\n    // only comment\n}\n",
        "/// doc\n// between doc and decl\nconst a = 1 cm\n",
        "garment towel { // g\n    max_stretch 95 cm // m\n    // trailing in block\n}\n",
        "strategy towel/3 {\n    grasp left at p fine_tune search 5 cm // inside the clause\n        max 3 cm\n}\n",
        "strategy towel/3 {}\n// gap\n\n\n\nconst a = 0\n",
        "const a = 1 cm\n\n\n\n// comment\n\nconst b = 2 cm\n",
        // Found by fuzzing: a unit is a whole word, so this is `10` and a field `x_stretch`.
        "garment jeans {\n    max_stretch 10x_stretch 75 cm\n}\n",
    ];
    for text in cases {
        check_laws(text).unwrap_or_else(|e| panic!("{e}"));
    }
    let out = format(cases[2]).unwrap();
    assert!(out.contains("    start right holds at lift // holder\n"), "{out}");
    assert!(out.contains("        approach from -x by 8 cm // c1\n"), "{out}");
}

#[test]
fn canonical_layout() {
    let ugly = "use common::{lift,reach}\nstrategy towel/3{start right holds at lift\ngrasp left at right+(10cm,0,-45 cm)pointing down approach from -x by reach fine_tune search 5 cm\nrelease right}";
    let want = "use common::{lift, reach}\n\nstrategy towel/3 {\n    start right holds at lift\n    grasp left at right + (10 cm, 0, -45 cm) pointing down\n        approach from -x by reach\n        fine_tune search 5 cm\n    release right\n}\n";
    assert_eq!(format(ugly).unwrap(), want);
    assert_eq!(format(want).unwrap(), want);
    // One clause fits on one line.
    let one = "strategy towel/3 {\n    grasp left at p fine_tune nearest\n}\n";
    assert_eq!(format(one).unwrap(), one);
    // Too long for one line: each clause on its own.
    let long = format!(
        "strategy towel/3 {{\n    slide onto {} advance 10 cm\n}}\n",
        "table.near_edge + (1 cm, 0, 0)".to_string() + &" + (1 cm, 0, 0)".repeat(5)
    );
    let out = format(&long).unwrap();
    assert!(out.contains("\n        advance 10 cm\n"), "{out}");
}

// ------------------------------------------------------------------------------------------ generated trees

fn n<T>(node: T) -> Node<T> {
    Node::new(node, Span::default())
}

fn ident() -> impl Strategy<Value = Ident> {
    prop::sample::select(vec!["lift", "reach", "home_left", "nearest", "lay_flat", "p2", "_q", "upper"])
        .prop_map(|s| n(s.to_string()))
}

fn quantity() -> impl Strategy<Value = Scalar> {
    (
        prop::sample::select(vec!["0", "8", "-45", "0.05", "1e-3", "12.5", "-0", "100"]),
        prop::option::of(prop::sample::select(vec!["cm", "m", "mm", "deg", "rad", "s", "ms", "cm/s", "m/s", "km"])),
    )
        .prop_map(|(num, unit)| {
            Scalar::Quantity(Quantity { number: n(num.to_string()), unit: unit.map(|u| n(u.to_string())) })
        })
}

fn scalar() -> impl Strategy<Value = Scalar> {
    prop_oneof![3 => quantity(), 1 => (any::<bool>(), ident()).prop_map(|(negated, name)| Scalar::Name { negated, name })]
}

fn tuple() -> impl Strategy<Value = Tuple> {
    prop::collection::vec(scalar().prop_map(n), 1..5).prop_map(|items| Tuple { items })
}

fn direction_word() -> impl Strategy<Value = Direction> {
    prop_oneof![
        (any::<bool>(), any::<bool>(), prop::sample::select(vec![AxisName::X, AxisName::Y, AxisName::Z]))
            .prop_map(|(negative, plus, axis)| Direction::Axis { negative, explicit_plus: plus && !negative, axis }),
        prop::sample::select(vec![
            DirWord::Up,
            DirWord::Down,
            DirWord::Forward,
            DirWord::Back,
            DirWord::Left,
            DirWord::Right,
            DirWord::Above,
            DirWord::Below
        ])
        .prop_map(Direction::Word),
    ]
}

fn direction() -> impl Strategy<Value = Direction> {
    prop_oneof![3 => direction_word(), 1 => tuple().prop_map(Direction::Tuple), 1 => ident().prop_map(Direction::Named)]
}

fn orientation() -> impl Strategy<Value = Orientation> {
    prop_oneof![
        (direction().prop_map(n), prop::option::of(scalar().prop_map(n)))
            .prop_map(|(direction, yaw)| Orientation::Pointing { direction, yaw }),
        tuple().prop_map(|t| Orientation::Rpy(n(t))),
        tuple().prop_map(|t| Orientation::Quat(n(t))),
        ident().prop_map(Orientation::Named),
    ]
}

fn vector() -> impl Strategy<Value = VectorExpr> {
    prop_oneof![
        tuple().prop_map(VectorExpr::Tuple),
        (any::<bool>(), ident()).prop_map(|(negated, name)| VectorExpr::Name { negated, name })
    ]
}

fn table_ref() -> impl Strategy<Value = TableRef> {
    prop::option::of(prop::sample::select(vec!["near_edge", "far_edge", "center", "nowhere"]))
        .prop_map(|m| TableRef { member: m.map(|s| n(s.to_string())) })
}

fn arm() -> impl Strategy<Value = ArmName> {
    prop::sample::select(vec![ArmName::Left, ArmName::Right])
}

fn arms() -> impl Strategy<Value = Arms> {
    prop_oneof![arm().prop_map(Arms::One), Just(Arms::Both)]
}

fn position() -> impl Strategy<Value = Position> {
    let base = prop_oneof![
        (tuple(), prop::option::of(prop::sample::select(vec![FrameName::Base, FrameName::Table])))
            .prop_map(|(t, f)| PosBase::Literal { tuple: n(t), frame: f.map(n) }),
        arm().prop_map(PosBase::Gripper),
        table_ref().prop_map(PosBase::Table),
        Just(PosBase::Home),
        ident().prop_map(PosBase::Named),
    ];
    let offset = (any::<bool>(), vector()).prop_map(|(negative, v)| n(Offset { negative, vector: n(v) }));
    (base, prop::collection::vec(offset, 0..3)).prop_map(|(b, offsets)| Position { base: n(b), offsets })
}

fn pose() -> impl Strategy<Value = PoseExpr> {
    (position(), prop::option::of(orientation())).prop_map(|(p, o)| PoseExpr { position: n(p), orientation: o.map(n) })
}

fn unique_by<T: Clone + std::fmt::Debug>(items: Vec<T>, key: impl Fn(&T) -> &'static str) -> Vec<T> {
    let mut seen = Vec::new();
    items
        .into_iter()
        .filter(|i| {
            if seen.contains(&key(i)) {
                false
            } else {
                seen.push(key(i));
                true
            }
        })
        .collect()
}

fn tune_body() -> impl Strategy<Value = TuneBody> {
    let max_value = || prop_oneof![scalar().prop_map(MaxValue::Scalar), tuple().prop_map(MaxValue::Tuple)];
    let clause = prop_oneof![
        (ident(), prop::option::of(direction()))
            .prop_map(|(f, d)| TuneClause::Pick(n(Pick { feature: f, direction: d.map(n) }))),
        max_value().prop_map(|m| TuneClause::Search(n(m))),
        max_value().prop_map(|m| TuneClause::Max(n(m))),
        vector().prop_map(|v| TuneClause::Offset(n(v))),
    ];
    (prop::option::of(ident()), prop::collection::vec(clause, 0..4)).prop_map(|(base, clauses)| {
        let mut clauses: Vec<_> = unique_by(clauses, TuneClause::keyword).into_iter().map(n).collect();
        if base.is_none() && clauses.is_empty() {
            clauses.push(n(TuneClause::Search(n(MaxValue::Scalar(Scalar::Quantity(Quantity {
                number: n("5".into()),
                unit: Some(n("cm".into())),
            }))))));
        }
        TuneBody { base, clauses }
    })
}

fn stmt() -> impl Strategy<Value = Stmt> {
    let grasp_clause = prop_oneof![
        (direction(), scalar()).prop_map(|(d, s)| GraspClause::Approach { from: n(d), distance: n(s) }),
        (direction(), scalar()).prop_map(|(d, s)| GraspClause::Retreat { direction: n(d), distance: n(s) }),
        tune_body().prop_map(|t| GraspClause::FineTune(n(t))),
    ];
    let motion = prop_oneof![
        (pose(), prop::collection::vec(pose().prop_map(n), 0..3)).prop_map(|(t, via)| Motion::To { target: n(t), via }),
        vector().prop_map(|v| Motion::By(n(v))),
    ];
    let target = (arms(), motion).prop_map(|(a, motion)| n(MoveTarget { arms: n(a), motion }));
    prop_oneof![
        (arm(), pose(), prop::option::of((arm(), pose()))).prop_map(|(h, at, o)| Stmt::Start {
            holder: n(h),
            at: n(at),
            other: o.map(|(arm, at)| n(StartOther { arm: n(arm), at: n(at) }))
        }),
        (arm(), pose(), prop::collection::vec(grasp_clause, 0..4)).prop_map(|(a, at, c)| Stmt::Grasp {
            arm: n(a),
            at: n(at),
            clauses: unique_by(c, GraspClause::keyword).into_iter().map(n).collect()
        }),
        arms().prop_map(|a| Stmt::Release { arms: n(a) }),
        (0..3u8, scalar(), 1..100u32, direction(), prop::option::of(scalar())).prop_map(|(k, v, pct, d, s)| {
            Stmt::Stretch {
                amount: n(match k {
                    0 => StretchAmount::To(n(v)),
                    1 => StretchAmount::ToSpan(n(pct.to_string())),
                    _ => StretchAmount::By(n(v)),
                }),
                along: n(d),
                speed: s.map(n),
            }
        }),
        (
            prop::option::of(table_ref()),
            position(),
            prop::collection::vec(
                prop_oneof![
                    scalar().prop_map(|s| SlideClause::Advance(n(s))),
                    scalar().prop_map(|s| SlideClause::Speed(n(s))),
                    orientation().prop_map(|o| SlideClause::Orientation(n(o)))
                ],
                0..4
            )
        )
            .prop_map(|(over, onto, c)| Stmt::Slide {
                over: over.map(n),
                onto: n(onto),
                clauses: unique_by(c, SlideClause::keyword).into_iter().map(n).collect()
            }),
        (prop::collection::vec(target, 1..3), prop::option::of(scalar()))
            .prop_map(|(targets, s)| Stmt::Move { targets, speed: s.map(n) }),
        scalar().prop_map(|s| Stmt::Wait { duration: n(s) }),
        ident().prop_map(|r| Stmt::Do { routine: r }),
    ]
}

fn docs() -> impl Strategy<Value = Vec<Node<String>>> {
    prop::collection::vec(
        prop::sample::select(vec!["", " One line.", " (x, y) = 1 // not a comment", "tight", " with `code`"])
            .prop_map(|s| n(s.to_string())),
        0..3,
    )
}

fn decl() -> impl Strategy<Value = Decl> {
    let block = || prop::collection::vec(stmt().prop_map(n), 0..5).prop_map(|stmts| n(Block { stmts }));
    let const_expr = prop_oneof![
        scalar().prop_map(ConstExpr::Scalar),
        tuple().prop_map(ConstExpr::Tuple),
        direction_word().prop_map(ConstExpr::Direction),
        orientation().prop_map(ConstExpr::Orientation),
    ];
    let kind = prop_oneof![
        (ident(), pose()).prop_map(|(name, v)| DeclKind::Pose { name, value: n(v) }),
        (ident(), const_expr).prop_map(|(name, v)| DeclKind::Const { name, value: n(v) }),
        (ident(), tune_body()).prop_map(|(name, b)| DeclKind::Tune { name, body: n(b) }),
        (prop::sample::select(vec!["towel", "t-shirt", "sock"]), prop::collection::vec((ident(), scalar()), 0..3))
            .prop_map(|(s, f)| DeclKind::Garment {
                shape: n(s.to_string()),
                fields: f.into_iter().map(|(name, value)| n(Field { name, value: n(value) })).collect()
            }),
        (arm(), pose()).prop_map(|(a, v)| DeclKind::Home { arm: n(a), value: n(v) }),
        (ident(), block()).prop_map(|(name, body)| DeclKind::Routine { name, body }),
        (
            prop::sample::select(vec!["towel", "tshirt", "t-shirt", "jeans"]),
            prop::sample::select(vec!["3", "10", "11"]),
            block()
        )
            .prop_map(|(s, c, body)| DeclKind::Strategy {
                id: n(StrategyIdAst { shape: n(s.to_string()), configuration: n(c.to_string()) }),
                body
            }),
    ];
    (docs(), kind).prop_map(|(docs, kind)| Decl { docs, kind: n(kind) })
}

fn file() -> impl Strategy<Value = File> {
    let item = prop_oneof![
        1 => (prop::collection::vec(ident(), 1..3), prop::collection::vec(ident(), 0..3)).prop_map(|(path, names)| Item::Use(Use { path, names })),
        4 => decl().prop_map(Item::Decl),
    ];
    (docs(), prop::collection::vec(item.prop_map(n), 0..6)).prop_map(|(docs, items)| File { docs, items })
}

/// Adds comments at line ends and on their own lines, chosen by `picks`.
fn sprinkle(text: &str, picks: &[u8]) -> String {
    let mut out = String::new();
    for (i, line) in text.lines().enumerate() {
        let pick = picks.get(i % picks.len().max(1)).copied().unwrap_or(0);
        if pick % 5 == 1 {
            let indent: String = line.chars().take_while(|c| *c == ' ').collect();
            out.push_str(&format!("{indent}// own {i}\n"));
        }
        out.push_str(line);
        if pick % 3 == 2 {
            out.push_str(&format!(" // end {i}"));
        }
        if pick % 7 == 3 {
            out.push_str("\n\n");
        }
        out.push('\n');
    }
    out
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    #[test]
    fn printed_trees_parse_back_and_are_stable(tree in file()) {
        let text = format_file(&tree, "");
        let back = parse(&text).map_err(|e| TestCaseError::fail(format!("{e}\n{text}")))?;
        prop_assert_eq!(&back, &tree, "{}", text);
        prop_assert_eq!(format(&text).unwrap(), text.clone());
        check_laws(&text).map_err(TestCaseError::fail)?;
    }

    #[test]
    fn laws_hold_with_comments_anywhere(tree in file(), picks in prop::collection::vec(any::<u8>(), 1..16)) {
        let text = sprinkle(&format_file(&tree, ""), &picks);
        prop_assert!(parse(&text).is_ok(), "{}", text);
        check_laws(&text).map_err(TestCaseError::fail)?;
    }
}
