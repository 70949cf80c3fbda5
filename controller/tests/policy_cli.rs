//! `controller policy init | inspect | verify` as a user runs them.
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn controller(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_controller"))
        .args(args)
        .output()
        .expect("run controller")
}

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ttfs-policy-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn init_then_inspect_then_verify() {
    let d = dir("ok");
    let f = d.join("tether.pol");
    let o = controller(&[
        "policy",
        "init",
        "--role",
        "tether",
        "--hidden",
        "64,32",
        "--seed",
        "9",
        "--out",
        s(&f),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = controller(&["policy", "inspect", s(&f)]);
    assert!(o.status.success());
    let text = String::from_utf8(o.stdout).unwrap();
    assert!(text.contains("role            tether\n"), "{text}");
    assert!(
        text.contains("layers          18 -> 64 relu -> 32 relu -> 3 tanh\n"),
        "{text}"
    );
    assert!(text.contains("seed            9\n"), "{text}");
    let o = controller(&["policy", "verify", s(&f), "--role", "tether"]);
    assert!(o.status.success());
    assert!(String::from_utf8(o.stdout)
        .unwrap()
        .contains(": ok, tether policy "));
    // The same seed writes the same bytes.
    let g = d.join("again.pol");
    controller(&[
        "policy",
        "init",
        "--role",
        "tether",
        "--hidden",
        "64,32",
        "--seed",
        "9",
        "--out",
        s(&g),
    ]);
    assert_eq!(std::fs::read(&f).unwrap(), std::fs::read(&g).unwrap());
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn verify_exits_non_zero_with_the_reason() {
    let d = dir("bad");
    let f = d.join("sat.pol");
    let o = controller(&[
        "policy",
        "init",
        "--role",
        "satellite",
        "--hidden",
        "16",
        "--seed",
        "1",
        "--out",
        s(&f),
    ]);
    assert!(o.status.success());
    let o = controller(&["policy", "verify", s(&f), "--role", "tether"]);
    assert!(!o.status.success());
    let err = String::from_utf8(o.stderr).unwrap();
    assert!(
        err.contains(
            "policy rejected: this is a satellite policy, the tether slot needs a tether policy"
        ),
        "{err}"
    );
    let mut bytes = std::fs::read(&f).unwrap();
    bytes[100] ^= 1;
    std::fs::write(&f, &bytes).unwrap();
    let o = controller(&["policy", "verify", s(&f)]);
    assert!(!o.status.success());
    assert!(String::from_utf8(o.stderr)
        .unwrap()
        .contains("policy rejected: CRC-32 mismatch"));
    let o = controller(&["policy", "inspect", s(&d.join("missing.pol"))]);
    assert!(!o.status.success());
    assert!(String::from_utf8(o.stderr)
        .unwrap()
        .contains("cannot read policy file"));
    std::fs::remove_dir_all(&d).ok();
}
