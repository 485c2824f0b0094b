//! The back end on the repository's strategy library: every example compiles to a plan, and the
//! plans' joint waypoints reproduce the designed Cartesian targets through forward kinematics.

use std::path::{Path, PathBuf};

use drape_compiler::ir::{Action, Orientation};
use drape_compiler::plan::{self, Plan};
use drape_compiler::{Options, Target, compile};
use drape_core::Arm;
use drape_grammar::diagnostics::HumanRenderer;
use drape_robot::nalgebra::{UnitQuaternion, Vector3};

fn library() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../strategies")
}

fn compiled() -> drape_compiler::Compiled {
    let target = Target::load(&library().join("workcell.ron")).expect("the repository's workcell");
    compile(&[library()], &Options::default(), &target)
}

#[test]
fn every_example_strategy_compiles() {
    let c = compiled();
    let r = HumanRenderer::plain();
    let text: String = c.report.diagnostics.iter().map(|d| r.render(d, &c.report.sources)).collect();
    for d in &c.report.diagnostics {
        let loc = d.primary.as_ref().and_then(|p| c.report.sources.location(p.file, p.span));
        println!(
            "{} {}:{} {}",
            d.code.id(),
            loc.as_ref().map_or("", |l| l.file.as_str()),
            loc.as_ref().map_or(0, |l| l.line),
            d.message
        );
    }
    assert!(!c.report.has_errors(), "{text}");
    assert_eq!(c.plans.len(), c.report.strategies.len());
    assert!(c.plans.len() >= 5, "{} plans", c.plans.len());
    for p in &c.plans {
        println!(
            "{} {:.1} s, {} steps, {} slots",
            p.header.strategy,
            p.header.duration,
            p.steps.len(),
            p.fine_tune_slots.len()
        );
        assert!(p.header.duration > 0.0);
        let again = Plan::from_ron(&p.to_ron(), Path::new("x")).expect("round trip");
        assert_eq!(&again, p);
    }
    println!("{text}");
}
