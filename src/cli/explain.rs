//! `drape explain CODE`: what a diagnostic code means, why it matters, an example and the fix.

use drape_grammar::diagnostics::{Code, CodeInfo};

use super::{Exit, Format};

/// Arguments of `drape explain`.
#[derive(Debug, clap::Args)]
pub struct ExplainArgs {
    /// A code (`E0303`) or its name (`grasp-while-holding`); without one, every code is listed.
    pub code: Option<String>,
}

/// Runs `drape explain`.
pub fn run(args: ExplainArgs, format: Format) -> Exit {
    let Some(key) = args.code else {
        match format {
            Format::Json => {
                let all: Vec<_> = Code::ALL.iter().map(|c| json(c.info())).collect();
                println!("{}", serde_json::to_string_pretty(&all).unwrap_or_default());
            }
            _ => {
                for c in Code::ALL {
                    let i = c.info();
                    println!("{}  {:<7}  {:<28} {}", i.id, i.severity.as_str(), i.name, i.summary);
                }
            }
        }
        return Exit::Ok;
    };
    let Some(code) = Code::lookup(&key) else {
        let hint =
            Code::suggest(&key).map(|c| format!("; did you mean {} ({})?", c.id(), c.name())).unwrap_or_default();
        eprintln!("error: no diagnostic code `{key}`{hint} (`drape explain` lists them all)");
        return Exit::Usage;
    };
    let i = code.info();
    match format {
        Format::Json => println!("{}", serde_json::to_string_pretty(&json(i)).unwrap_or_default()),
        _ => {
            println!("{} {} ({})", i.id, i.name, i.severity.as_str());
            println!("{}\n", i.summary);
            for (title, text) in [("What", i.what), ("Why", i.why)] {
                println!("{title}\n{}\n", wrap(text, 96, "  "));
            }
            println!("Example");
            for line in i.example.lines() {
                println!("    {line}");
            }
            println!("\nFix\n{}", wrap(i.fix, 96, "  "));
        }
    }
    Exit::Ok
}

fn json(i: &CodeInfo) -> serde_json::Value {
    serde_json::json!({
        "id": i.id, "name": i.name, "severity": i.severity.as_str(), "summary": i.summary,
        "what": i.what, "why": i.why, "example": i.example, "fix": i.fix,
    })
}

/// Greedy word wrap with an indent.
fn wrap(text: &str, width: usize, indent: &str) -> String {
    let mut out = String::new();
    let mut line = String::new();
    for word in text.split_whitespace() {
        if !line.is_empty() && indent.len() + line.len() + 1 + word.len() > width {
            out.push_str(indent);
            out.push_str(&line);
            out.push('\n');
            line.clear();
        }
        if !line.is_empty() {
            line.push(' ');
        }
        line.push_str(word);
    }
    if !line.is_empty() {
        out.push_str(indent);
        out.push_str(&line);
    }
    out
}
