//! What the repository promises about itself: the container's toolchain can build the
//! workspace (its Rust is at least the workspace's `rust-version`).
use std::path::Path;

fn root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

/// "1.89" or "1.89.0" as (major, minor).
fn version(s: &str) -> (u32, u32) {
    let mut it = s.split('.').map(|p| p.parse::<u32>().unwrap_or(0));
    (it.next().unwrap_or(0), it.next().unwrap_or(0))
}

#[test]
fn the_containerfile_toolchain_satisfies_the_workspace_rust_version() {
    let cargo = std::fs::read_to_string(root().join("Cargo.toml")).unwrap();
    let table: toml::Table = toml::from_str(&cargo).unwrap();
    let needed = table["workspace"]["package"]["rust-version"]
        .as_str()
        .expect("the workspace declares a rust-version");
    let file = std::fs::read_to_string(root().join("deploy/Containerfile")).unwrap();
    let image = file
        .lines()
        .find_map(|l| l.trim().strip_prefix("FROM "))
        .and_then(|l| l.split_whitespace().next())
        .expect("a FROM line");
    let tag = image
        .rsplit_once(":")
        .map(|(_, t)| t)
        .expect("the rust image has a tag");
    assert!(
        image.contains("/rust:"),
        "the build stage is not a rust image: {image}"
    );
    let have = version(tag.split('-').next().unwrap());
    assert!(
        have >= version(needed),
        "deploy/Containerfile builds with {tag} but the workspace needs Rust {needed}"
    );
}
