//! Every test file of the workspace is built. A crate with `autotests = false` (one `integration`
//! binary of its files, docs/testing.md "The test binaries") builds only the `[[test]]` targets
//! its Cargo.toml lists, so a file of its tests/ that is neither one of them nor declared in its
//! tests/main.rs would never be compiled or run, and no run would say so.
use std::path::{Path, PathBuf};

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()))
}

fn manifest(path: &Path) -> toml::Table {
    toml::from_str(&read(path)).unwrap_or_else(|e| panic!("{} is not TOML: {e}", path.display()))
}

#[test]
fn every_test_file_of_the_workspace_is_in_a_test_binary() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let workspace = manifest(&root.join("Cargo.toml"));
    let members = workspace["workspace"]["members"]
        .as_array()
        .expect("the workspace lists its members");
    let mut checked = 0;
    let mut missing: Vec<PathBuf> = Vec::new();
    for member in members {
        let dir = root.join(member.as_str().expect("a member is a path"));
        let crate_manifest = manifest(&dir.join("Cargo.toml"));
        let autotests = crate_manifest["package"]
            .get("autotests")
            .and_then(toml::Value::as_bool)
            .unwrap_or(true);
        if autotests {
            continue;
        }
        let targets: Vec<String> = crate_manifest
            .get("test")
            .and_then(toml::Value::as_array)
            .into_iter()
            .flatten()
            .filter_map(|t| t.get("path")?.as_str().map(str::to_string))
            .collect();
        let main = std::fs::read_to_string(dir.join("tests/main.rs")).unwrap_or_default();
        let mut files: Vec<String> = std::fs::read_dir(dir.join("tests"))
            .unwrap_or_else(|e| panic!("cannot list {}/tests: {e}", dir.display()))
            .flatten()
            .map(|e| e.file_name().to_string_lossy().to_string())
            .filter(|name| name.ends_with(".rs"))
            .collect();
        files.sort();
        for name in files {
            checked += 1;
            let in_a_target = targets.iter().any(|p| *p == format!("tests/{name}"));
            let a_module = main.contains(&format!("#[path = \"{name}\"]"));
            if !in_a_target && !a_module {
                missing.push(dir.join("tests").join(&name));
            }
        }
    }
    assert!(
        checked > 0,
        "no crate of the workspace has autotests = false: this test checks nothing"
    );
    assert!(
        missing.is_empty(),
        "these test files are in no test binary (their crate has autotests = false): {missing:?}; \
         declare each as a module in its crate's tests/main.rs (`#[path = \"FILE.rs\"] mod FILE;`) \
         or list it as a [[test]] in its Cargo.toml"
    );
}
