fn main() {
    let path = std::env::args().nth(1).unwrap();
    let text = std::fs::read_to_string(path).unwrap();
    match drape_grammar::format(&text) {
        Ok(f) => print!("{f}"),
        Err(e) => println!("ERR {e:?}"),
    }
}
