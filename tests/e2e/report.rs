//! The README's headline table and docs/results.md are what `unbolt report tables` makes
//! from the records committed in docs/results/.

use crate::support::{repo_root, unbolt};

#[test]
fn the_readme_and_results_page_are_generated_from_the_committed_records() {
    let root = repo_root();
    let mut records: Vec<String> = std::fs::read_dir(root.join("docs/results"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".json"))
        .map(|n| format!("docs/results/{n}"))
        .collect();
    records.sort();
    assert!(!records.is_empty(), "docs/results/ holds no records");
    unbolt()
        .current_dir(&root)
        .args(["report", "tables"])
        .args(&records)
        .args([
            "--out",
            "docs/results.md",
            "--readme",
            "README.md",
            "--check",
        ])
        .assert()
        .success();
}
