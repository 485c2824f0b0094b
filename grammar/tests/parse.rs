//! Parser: trees, spans, docs, and the human error messages.

use drape_grammar::ast::*;
use drape_grammar::{KEYWORDS, Node, Span, parse};

const TOWEL: &str = "//! Towel 3.
use common::{lift, reach}

/// Lowest corner first.
/// Then the adjacent one.
strategy towel/3 {
    start right holds at lift // the garment hangs here
    grasp left at right + (10 cm, 0, -45 cm) pointing down yaw 90 deg
        approach from -x by reach
        retreat up by 5 cm
        fine_tune nearest max (30 cm, 30 cm, 30 cm) offset (0, 0, 1 cm)
    release right
    stretch to 60 cm along y at 5 cm/s
    slide over table.near_edge onto (0.05 m, 0, 2 cm) in table advance 40 cm at 10 cm/s
    move left to home via left + (0, 0, 10 cm), (1 m, 0, 0) in base, right by (0, 0, 5cm) at 1 m/s
    wait 500 ms
    do lay_flat
}
";

fn strategy(file: &File) -> (&Node<StrategyIdAst>, &Block, &Decl) {
    for item in &file.items {
        if let Item::Decl(d) = &item.node
            && let DeclKind::Strategy { id, body } = &d.kind.node
        {
            return (id, &body.node, d);
        }
    }
    panic!("no strategy")
}

#[test]
fn parses_every_statement() {
    let file = parse(TOWEL).unwrap();
    assert_eq!(file.docs.len(), 1);
    assert_eq!(file.docs[0].node, " Towel 3.");
    let Item::Use(u) = &file.items[0].node else { panic!() };
    assert_eq!(u.path[0].node, "common");
    assert_eq!(u.names.iter().map(|n| n.node.as_str()).collect::<Vec<_>>(), ["lift", "reach"]);
    let (id, body, decl) = strategy(&file);
    assert_eq!((id.shape.node.as_str(), id.configuration.node.as_str()), ("towel", "3"));
    assert_eq!(
        decl.docs.iter().map(|d| d.node.as_str()).collect::<Vec<_>>(),
        [" Lowest corner first.", " Then the adjacent one."]
    );
    let kinds: Vec<&str> = body.stmts.iter().map(|s| s.keyword()).collect();
    assert_eq!(kinds, ["start", "grasp", "release", "stretch", "slide", "move", "wait", "do"]);
    let Stmt::Grasp { clauses, at, .. } = &body.stmts[1].node else { panic!() };
    assert_eq!(clauses.iter().map(|c| c.keyword()).collect::<Vec<_>>(), ["approach", "retreat", "fine_tune"]);
    let Some(o) = &at.orientation else { panic!() };
    assert!(matches!(&o.node, Orientation::Pointing { yaw: Some(_), .. }));
    let Stmt::Move { targets, speed } = &body.stmts[5].node else { panic!() };
    assert_eq!(targets.len(), 2);
    let Motion::To { via, .. } = &targets[0].node.motion else { panic!() };
    assert_eq!(via.len(), 2, "the via list stops before `right by`");
    assert!(matches!(targets[1].node.motion, Motion::By(_)));
    assert!(speed.is_some());
}

#[test]
fn spans_point_at_the_source_without_trailing_comments() {
    let file = parse(TOWEL).unwrap();
    let (_, body, _) = strategy(&file);
    let start = &body.stmts[0];
    assert_eq!(&TOWEL[start.span.start..start.span.end], "start right holds at lift");
    let Stmt::Grasp { arm, .. } = &body.stmts[1].node else { panic!() };
    assert_eq!(&TOWEL[arm.span.start..arm.span.end], "left");
    let Stmt::Slide { onto, .. } = &body.stmts[4].node else { panic!() };
    assert_eq!(&TOWEL[onto.span.start..onto.span.end], "(0.05 m, 0, 2 cm) in table");
}

#[test]
fn quantities_keep_their_text() {
    let file = parse("const a = -0.05 m\nconst b = 5cm/s\nconst c = 1e-3 rad\nconst d = 0\n").unwrap();
    let texts: Vec<(String, Option<String>)> = file
        .items
        .iter()
        .map(|i| match &i.node {
            Item::Decl(Decl { kind: drape_grammar::Node { node: DeclKind::Const { value, .. }, .. }, .. }) => {
                match &value.node {
                    ConstExpr::Scalar(Scalar::Quantity(q)) => {
                        (q.number.node.clone(), q.unit.as_ref().map(|u| u.node.clone()))
                    }
                    other => panic!("{other:?}"),
                }
            }
            _ => panic!(),
        })
        .collect();
    assert_eq!(
        texts,
        [
            ("-0.05".into(), Some("m".into())),
            ("5".into(), Some("cm/s".into())),
            ("1e-3".into(), Some("rad".into())),
            ("0".into(), None)
        ]
    );
}

#[test]
fn units_stay_on_the_number_line() {
    // `wait 2` then a statement on the next line: `do` is not a unit.
    let file = parse("routine r {\n    wait 2\n    do r\n}\n").unwrap();
    let Item::Decl(d) = &file.items[0].node else { panic!() };
    let DeclKind::Routine { body, .. } = &d.kind.node else { panic!() };
    assert_eq!(body.stmts.len(), 2);
}

#[test]
fn every_reserved_word_is_rejected_as_a_name_and_only_those() {
    for k in KEYWORDS {
        assert!(parse(&format!("const {k} = 1 cm")).is_err(), "`{k}` should be reserved");
        assert!(parse(&format!("const {k}_x = 1 cm")).is_ok(), "`{k}_x` is a name");
    }
    for name in ["lift", "reach", "home_left", "x1", "upper", "tablet", "do_it"] {
        assert!(parse(&format!("const {name} = 1 cm")).is_ok(), "`{name}` is a name");
    }
}

fn err(text: &str) -> drape_grammar::SyntaxError {
    parse(text).expect_err("should not parse")
}

#[test]
fn error_messages_say_what_is_expected() {
    let e = err("const reach 8 cm");
    assert_eq!(e.message, "expected `=`, found `8`");
    assert_eq!(e.span, Span::new(12, 13));

    let e = err("strategy towel/3 {\n    start right holds lift\n}");
    assert_eq!(e.message, "expected `at`, found `lift`");

    let e = err("strategy towel/3 {\n    grasp left at p approach from -x by\n}");
    assert!(e.message.starts_with("expected a length such as `8 cm`"), "{}", e.message);
    assert!(e.message.ends_with("found `}`"), "{}", e.message);

    let e = err("strategy towel/3 {\n    graspx left at p\n}");
    assert!(e.message.starts_with("expected a statement (`start`, `grasp`"), "{}", e.message);
    assert!(e.message.ends_with("found `graspx`"), "{}", e.message);

    let e = err("strategy towel/3 { wait }");
    assert!(e.message.starts_with("expected a duration such as `2 s`"), "{}", e.message);

    let e = err("strategy towel/3 { move left to p at }");
    assert!(e.message.starts_with("expected a speed such as `10 cm/s`"), "{}", e.message);

    let e = err("strategy towel/3 { stretch to 60 cm along }");
    assert!(e.message.starts_with("expected a direction"), "{}", e.message);

    let e = err("pose p = (1 cm, 2 cm, 3 cm) in world");
    assert_eq!(e.message, "expected a frame (`base` or `table`), found `world`");

    let e = err("strategy towel/3 {\n    start right holds at lift\n");
    assert!(e.message.ends_with("found end of file"), "{}", e.message);
    assert_eq!(e.help.as_deref(), Some("a block is not closed: add the missing `}`"));
    assert!(!e.span.is_empty(), "drawn at the last character");

    let e = err("const y = 3 cm");
    assert!(e.help.unwrap().contains("reserved word"));

    let e = err("strategy towel/3 {\n  /// doc\n  wait 2 s\n}");
    assert_eq!(e.message, "this doc comment (`///`) documents nothing");

    let e = err("/// doc\nuse common::{a}");
    assert!(e.message.starts_with("expected a declaration"), "{}", e.message);
    assert!(e.help.unwrap().contains("doc comment"));

    let e = err("strategy towel/3 { grasp left at p fine_tune search 1 cm search 2 cm }");
    assert_eq!(e.message, "`search` is given twice");
}

#[test]
fn odd_input_is_an_error_not_a_panic() {
    for text in
        ["", "\u{FEFF}", "}", "{{{{", "strategy", "pose p = ((((", "const a = 1e", "use ::{}", "é", "\u{0}", "//"]
    {
        let _ = parse(text);
    }
    assert!(parse("").unwrap().items.is_empty());
    assert!(parse("\u{FEFF}const a = 1 cm\n").is_ok(), "a byte-order mark is skipped");
}
