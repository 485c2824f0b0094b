//! `drape render PLAN -o FILE.svg`: a top and a side view of a plan, to look at before the robot moves.

use std::path::PathBuf;

use drape_compiler::BackendOptions;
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

/// Runs `drape render`. A plan that fails the runtime's verification is still drawn (to look at
/// what is wrong), with a banner across the drawing, a warning, and exit status 1.
pub fn run(args: RenderArgs, format: Format) -> Exit {
    let plan = match Plan::load(&args.plan) {
        Ok(p) => p,
        Err(e) => return super::fail(format, Exit::Usage, super::plan_error_code(&e), Some(&args.plan), e),
    };
    let target =
        match super::compile::target_for(args.workcell.as_deref(), std::slice::from_ref(&plan.header.source), format) {
            Ok(t) => t,
            Err(e) => return e,
        };
    let unverified = drape_compiler::verify::check(&plan, &target, &BackendOptions::default()).err();
    let mut svg = plan_svg(&plan, &target.workcell);
    if let Some(f) = &unverified {
        eprintln!(
            "warning: UNVERIFIED PLAN, drawn only to show what is wrong; the robot will not run it:\n{}",
            f.details()
        );
        let banner = format!(
            "<rect x=\"0\" y=\"0\" width=\"100%\" height=\"28\" fill=\"#c00\"/><text x=\"8\" y=\"19\" font-family=\"sans-serif\" font-size=\"15\" fill=\"#fff\">UNVERIFIED PLAN ({}): the runtime refuses it; recompile with drape compile</text></svg>",
            f.code()
        );
        if let Some(at) = svg.rfind("</svg>") {
            svg.replace_range(at.., &banner);
        }
    }
    if let Err(e) = drape_core::write_atomic(&args.output, svg.as_bytes()) {
        return super::fail(
            format,
            Exit::Usage,
            None,
            Some(&args.output),
            format!("cannot write {}: {e}", args.output.display()),
        );
    }
    if format == Format::Human {
        println!("wrote {}: {} steps of {}", args.output.display(), plan.steps.len(), plan.header.strategy);
    }
    match unverified {
        Some(f) => {
            if format == Format::Json {
                let object = serde_json::json!({"error": {"code": f.code().id(), "message": f.to_string(), "file": args.plan.display().to_string(), "exit": 1}, "faults": f.faults, "wrote": args.output.display().to_string()});
                println!("{object}");
            }
            Exit::Diagnostics
        }
        None => Exit::Ok,
    }
}
