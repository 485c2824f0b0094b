//! Parser and formatter: never panic, and the formatter's laws hold for every input that parses.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = drape_grammar::diagnostics::decode_text(data) else { return };
    let Ok(file) = drape_grammar::parse(&text) else { return };
    let once = drape_grammar::format_file(&file, &text);
    let reparsed = drape_grammar::parse(&once).expect("formatted text parses");
    assert_eq!(reparsed, file, "parse(fmt(x)) == parse(x)");
    let twice = drape_grammar::format(&once).expect("formatted text formats");
    assert_eq!(twice, once, "fmt(fmt(x)) == fmt(x)");
    let before: Vec<String> = drape_grammar::comments::comments(&text).into_iter().map(|c| c.text).collect();
    let after: Vec<String> = drape_grammar::comments::comments(&once).into_iter().map(|c| c.text).collect();
    assert_eq!(before, after, "comments are kept, in order");
});
