//! `drape fmt [--check] [PATH...|-]`: the canonical layout.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use drape_compiler::{FsLoader, Loader, PathKind, strategy_files};
use drape_grammar::diagnostics::{Code, Diagnostic, HumanRenderer, SourceMap, decode_text};
use drape_grammar::{Span, format};

use super::{Exit, Format};

/// Arguments of `drape fmt`.
#[derive(Debug, clap::Args)]
pub struct FmtArgs {
    /// Files or folders to format in place (every `*.drape` below a folder); `-` formats stdin to
    /// stdout [default: the current folder].
    pub paths: Vec<PathBuf>,
    /// Change nothing: list the files that are not formatted and exit 1 if there are any.
    #[arg(long)]
    pub check: bool,
}

/// Runs `drape fmt`.
pub fn run(args: FmtArgs, format: Format) -> Exit {
    let mut sources = SourceMap::new();
    let mut diagnostics = Vec::new();
    let mut changed: Vec<String> = Vec::new();
    let mut io_error = false;
    let mut files = 0;
    let paths = if args.paths.is_empty() { vec![PathBuf::from(".")] } else { args.paths.clone() };
    for path in &paths {
        if path.as_os_str() == "-" {
            let mut bytes = Vec::new();
            let limit = drape_core::TEXT_INPUT_LIMIT;
            if let Err(e) = std::io::stdin().take(limit + 1).read_to_end(&mut bytes) {
                eprintln!("error: cannot read stdin: {e}");
                io_error = true;
                continue;
            }
            if bytes.len() as u64 > limit {
                eprintln!("error: stdin is more than the {} MB drape reads as a strategy", limit >> 20);
                io_error = true;
                continue;
            }
            files += 1;
            if let Some((text, formatted)) =
                format_bytes("<stdin>", Path::new("-"), &bytes, &mut sources, &mut diagnostics)
            {
                if args.check {
                    if text != formatted {
                        changed.push("<stdin>".to_string());
                    }
                } else {
                    let _ = std::io::stdout().write_all(formatted.as_bytes());
                }
            }
            continue;
        }
        let found = match FsLoader.kind(path) {
            PathKind::Dir => {
                let (files, problems) = strategy_files(&FsLoader, path);
                for p in problems {
                    eprintln!("error: {}", p.message);
                    io_error = true;
                }
                files
            }
            PathKind::File => vec![path.clone()],
            PathKind::Missing | PathKind::Broken => {
                eprintln!("error: {}: no such file or folder", path.display());
                io_error = true;
                continue;
            }
        };
        for file in found {
            files += 1;
            let bytes = match drape_core::read_input(&file, drape_core::TEXT_INPUT_LIMIT) {
                Ok(b) => b,
                Err(e) => {
                    eprintln!("error: cannot read {}: {e}", file.display());
                    io_error = true;
                    continue;
                }
            };
            let name = file.display().to_string();
            let Some((text, formatted)) = format_bytes(&name, &file, &bytes, &mut sources, &mut diagnostics) else {
                continue;
            };
            if text == formatted {
                continue;
            }
            changed.push(name);
            if !args.check
                && let Err(e) = drape_core::write_atomic(&file, formatted.as_bytes())
            {
                eprintln!("error: cannot write {}: {e}", file.display());
                io_error = true;
            }
        }
    }
    match format {
        Format::Json => {
            let json = serde_json::json!({
                "files": files,
                "changed": changed,
                "check": args.check,
                "diagnostics": drape_grammar::diagnostics::json_report(&diagnostics, &sources, files).diagnostics,
            });
            println!("{}", serde_json::to_string_pretty(&json).unwrap_or_default());
        }
        Format::Human | Format::Github => {
            let renderer = HumanRenderer::for_stderr();
            for d in &diagnostics {
                eprint!("{}", renderer.render(d, &sources));
            }
            let verb = if args.check { "not formatted" } else { "formatted" };
            for c in &changed {
                if c != "<stdin>" || args.check {
                    println!("{verb}: {c}");
                }
            }
        }
    }
    if io_error {
        Exit::Usage
    } else if !diagnostics.is_empty() || (args.check && !changed.is_empty()) {
        Exit::Diagnostics
    } else {
        Exit::Ok
    }
}

/// The text and its formatted form, or `None` (with a diagnostic) when it cannot be formatted.
fn format_bytes(
    name: &str,
    path: &Path,
    bytes: &[u8],
    sources: &mut SourceMap,
    diagnostics: &mut Vec<Diagnostic>,
) -> Option<(String, String)> {
    match decode_text(bytes) {
        Err(bad) => {
            let id = sources.add(name, path, bad.printable.clone());
            let at = bad.offset.min(bad.printable.len());
            diagnostics.push(
                Diagnostic::new(Code::NotText, format!("this file is not UTF-8 text: {}", bad.reason)).with_primary(
                    id,
                    Span::new(at, (at + 1).min(bad.printable.len())),
                    "here",
                ),
            );
            None
        }
        Ok(text) => match format(&text) {
            Ok(formatted) => Some((text, formatted)),
            Err(e) => {
                let id = sources.add(name, path, text);
                diagnostics.push(e.to_diagnostic(id));
                None
            }
        },
    }
}
