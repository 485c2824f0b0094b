//! The run-trace reader: any bytes are a trace or an error, never a panic; a trace that reads
//! has at least one record and summarises.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = Path::new("fuzz.jsonl");
    match drape_runtime::parse_trace(data, path) {
        Ok(trace) => {
            assert!(!trace.lines.is_empty());
            let summary = trace.summary(path);
            let _ = summary.to_string();
        }
        Err(e) => {
            let _ = e.to_string();
        }
    }
});
