//! `drape explain`: every code explains itself.

use drape_grammar::diagnostics::Code;

use super::support::drape;

#[test]
fn every_code_has_what_why_example_fix() {
    for c in Code::ALL {
        for key in [c.id().to_string(), c.name().to_string(), c.id().to_lowercase()] {
            let o = drape(&["explain", &key]);
            assert_eq!(o.status.code(), Some(0), "{key}");
            let out = String::from_utf8_lossy(&o.stdout);
            assert!(out.starts_with(&format!("{} {}", c.id(), c.name())), "{out}");
            for section in ["\nWhat\n", "\nWhy\n", "\nExample\n", "\nFix\n"] {
                assert!(out.contains(section), "{key}: no {section:?} in\n{out}");
            }
        }
    }
}

#[test]
fn json_list_and_unknown_codes() {
    let o = drape(&["--format", "json", "explain", "E0306"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["name"], "garment-dropped");
    assert!(v["fix"].as_str().unwrap().contains("slide"));
    let o = drape(&["explain"]);
    assert_eq!(String::from_utf8_lossy(&o.stdout).lines().count(), Code::ALL.len());
    let o = drape(&["explain", "E0399"]);
    assert_eq!(o.status.code(), Some(2));
    let o = drape(&["explain", "garment-droped"]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("did you mean E0306"));
}
