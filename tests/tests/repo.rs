//! What the repository promises about itself: the toolchains it names (rust-toolchain.toml,
//! read by rustup, and the container's rust image) can build the workspaces (each is at least
//! their `rust-version`), and rust-toolchain.toml names what the README's test command needs.
use std::path::Path;

fn root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

/// "1.89" or "1.89.0" as (major, minor).
fn version(s: &str) -> (u32, u32) {
    let mut it = s.split('.').map(|p| p.parse::<u32>().unwrap_or(0));
    (it.next().unwrap_or(0), it.next().unwrap_or(0))
}

fn toml_file(path: &str) -> toml::Table {
    let text = std::fs::read_to_string(root().join(path)).unwrap();
    toml::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// The `rust-version` each workspace declares: the root's and firmware/'s (its own workspace).
fn rust_versions() -> Vec<(&'static str, String)> {
    let root = toml_file("Cargo.toml");
    let firmware = toml_file("firmware/Cargo.toml");
    let get = |v: Option<&toml::Value>, what: &str| {
        v.and_then(toml::Value::as_str)
            .unwrap_or_else(|| panic!("{what} declares no rust-version"))
            .to_string()
    };
    vec![
        (
            "Cargo.toml",
            get(
                root["workspace"]["package"].get("rust-version"),
                "Cargo.toml",
            ),
        ),
        (
            "firmware/Cargo.toml",
            get(
                firmware["package"].get("rust-version"),
                "firmware/Cargo.toml",
            ),
        ),
    ]
}

/// The rust image's tag in deploy/Containerfile's first FROM line, e.g. "1.95-bookworm".
fn containerfile_tag() -> String {
    let file = std::fs::read_to_string(root().join("deploy/Containerfile")).unwrap();
    let image = file
        .lines()
        .find_map(|l| l.trim().strip_prefix("FROM "))
        .and_then(|l| l.split_whitespace().next())
        .expect("a FROM line");
    assert!(
        image.contains("/rust:"),
        "the build stage is not a rust image: {image}"
    );
    image
        .rsplit_once(":")
        .map(|(_, t)| t.to_string())
        .expect("the rust image has a tag")
}

#[test]
fn the_containerfile_toolchain_satisfies_the_workspace_rust_version() {
    let tag = containerfile_tag();
    let have = version(tag.split('-').next().unwrap());
    for (file, needed) in rust_versions() {
        assert!(
            have >= version(&needed),
            "deploy/Containerfile builds with {tag} but {file} needs Rust {needed}"
        );
    }
}

#[test]
fn rust_toolchain_toml_pins_a_toolchain_that_builds_both_workspaces_and_the_firmware() {
    let file = toml_file("rust-toolchain.toml");
    let t = file["toolchain"]
        .as_table()
        .expect("rust-toolchain.toml has a [toolchain] table");
    let channel = t["channel"].as_str().expect("a channel");
    // A version, not "stable": what rustup installs on a fresh machine is what CI tested.
    let parts: Vec<&str> = channel.split('.').collect();
    assert!(
        parts.len() == 3 && parts.iter().all(|p| p.parse::<u32>().is_ok()),
        "rust-toolchain.toml's channel {channel:?} is not a release such as \"1.95.0\""
    );
    for (file, needed) in rust_versions() {
        assert!(
            version(channel) >= version(&needed),
            "rust-toolchain.toml names Rust {channel} but {file} needs Rust {needed}"
        );
    }
    // One toolchain: the container builds with the same release.
    let tag = containerfile_tag();
    assert_eq!(
        version(tag.split('-').next().unwrap()),
        version(channel),
        "deploy/Containerfile builds with {tag}, rust-toolchain.toml names {channel}"
    );
    let list = |key: &str| -> Vec<&str> {
        t.get(key)
            .and_then(toml::Value::as_array)
            .map(|a| a.iter().filter_map(toml::Value::as_str).collect())
            .unwrap_or_default()
    };
    // `.ci/run` checks formatting and lints; the firmware and the no_std core build for the
    // Cortex-M4F.
    for c in ["rustfmt", "clippy"] {
        assert!(
            list("components").contains(&c),
            "rust-toolchain.toml lacks {c}"
        );
    }
    let firmware = std::fs::read_to_string(root().join("firmware/.cargo/config.toml")).unwrap();
    let target: toml::Table = toml::from_str(&firmware).unwrap();
    let target = target["build"]["target"].as_str().unwrap();
    assert!(
        list("targets").contains(&target),
        "rust-toolchain.toml does not name {target}, the firmware's target"
    );
}
