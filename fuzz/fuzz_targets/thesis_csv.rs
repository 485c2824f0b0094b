//! The thesis CSV importer: any stage file is rows or diagnostics, never a panic, and when every
//! row is read the strategy it makes parses (the importer never writes a file drape cannot read).
#![no_main]

use drape_compiler::thesis_csv::{parse, to_strategy};
use drape_core::{Configuration, Shape};
use drape_grammar::diagnostics::{HumanRenderer, SourceMap};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let mut sources = SourceMap::new();
    let file = sources.add("designing_stage_1.csv", "designing_stage_1.csv", text);
    let (rows, diagnostics) = parse(text, file);
    let renderer = HumanRenderer::plain();
    for d in &diagnostics {
        let _ = renderer.render(d, &sources);
    }
    if diagnostics.iter().any(|d| d.is_error()) {
        return;
    }
    let strategy = to_strategy(&[rows], Shape::Towel, Configuration::new(1).unwrap(), std::path::Path::new("fuzz"));
    if let Err(e) = drape_grammar::parse(&strategy) {
        panic!("the imported strategy does not parse: {}\n{strategy}", e.message);
    }
});
