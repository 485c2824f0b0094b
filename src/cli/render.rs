//! `drape render PLAN -o FILE.svg`: a top and a side view of a plan, to look at before the robot moves.

use std::path::PathBuf;

use drape_compiler::plan::Plan;
use drape_compiler::render::plan_svg;

use super::{Exit, Format};

/// Arguments of `drape render`.
#[derive(Debug, clap::Args)]
pub struct RenderArgs {
    /// A plan file (`drape compile`).
    pub plan: PathBuf,
    /// The SVG file to write.
    #[arg(short, long, value_name = "FILE")]
    pub output: PathBuf,
    /// The workcell whose table is drawn [default: as for `drape compile`].
    #[arg(long, value_name = "FILE")]
    pub workcell: Option<PathBuf>,
}

/// Runs `drape render`.
pub fn run(args: RenderArgs, format: Format) -> Exit {
    let plan = match Plan::load(&args.plan) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: {e}");
            return Exit::Usage;
        }
    };
    let target = match super::compile::target_for(args.workcell.as_deref(), std::slice::from_ref(&plan.header.source)) {
        Ok(t) => t,
        Err(e) => return e,
    };
    if plan.header.hashes.workcell != target.workcell_hash {
        eprintln!("warning: the plan was compiled for another workcell than the one drawn");
    }
    let svg = plan_svg(&plan, &target.workcell);
    if let Err(e) = drape_core::write_atomic(&args.output, svg.as_bytes()) {
        eprintln!("error: cannot write {}: {e}", args.output.display());
        return Exit::Usage;
    }
    if format == Format::Human {
        println!("wrote {}: {} steps of {}", args.output.display(), plan.steps.len(), plan.header.strategy);
    }
    Exit::Ok
}
