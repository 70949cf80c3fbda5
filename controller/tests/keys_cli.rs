//! `controller keys init` and `controller policy sign` as a user runs them.
use std::os::unix::fs::PermissionsExt as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn controller(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_controller"))
        .args(args)
        .output()
        .expect("run controller")
}

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ttfs-keys-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn init_policy(d: &Path, role: &str) -> PathBuf {
    let f = d.join(format!("{role}.policy"));
    let o = controller(&[
        "policy",
        "init",
        "--role",
        role,
        "--hidden",
        "16",
        "--seed",
        "3",
        "--out",
        s(&f),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    f
}

#[test]
fn keys_init_writes_a_private_secret_key_and_never_overwrites_one() {
    let d = dir("init");
    let keys = d.join("keys");
    let o = controller(&["keys", "init", "--out", s(&keys)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let secret = keys.join("policy-signing.key");
    let public = keys.join("policy-signing.pub");
    assert_eq!(
        std::fs::metadata(&secret).unwrap().permissions().mode() & 0o777,
        0o600
    );
    let text = std::fs::read_to_string(&public).unwrap();
    assert!(
        text.starts_with("ttfs-policy-key ed25519 public "),
        "{text}"
    );
    let before = std::fs::read(&secret).unwrap();
    let o = controller(&["keys", "init", "--out", s(&keys)]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("refusing to overwrite a key"),
        "{}",
        stderr(&o)
    );
    assert_eq!(
        std::fs::read(&secret).unwrap(),
        before,
        "the secret key is untouched"
    );
    // Two pairs are two keys.
    let o = controller(&["keys", "init", "--out", s(&d.join("other"))]);
    assert!(o.status.success());
    assert_ne!(
        std::fs::read(d.join("other/policy-signing.pub")).unwrap(),
        text.as_bytes()
    );
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn policy_sign_counts_up_and_inspect_shows_the_signature() {
    let d = dir("sign");
    let keys = d.join("keys");
    assert!(controller(&["keys", "init", "--out", s(&keys)])
        .status
        .success());
    let key = keys.join("policy-signing.key");
    let f = init_policy(&d, "satellite");
    let o = controller(&["policy", "inspect", s(&f)]);
    assert!(
        stdout(&o).contains("signature       none (unsigned)\n"),
        "{}",
        stdout(&o)
    );
    let signed = d.join("signed.policy");
    let o = controller(&[
        "policy",
        "sign",
        "--key",
        s(&key),
        s(&f),
        "--out",
        s(&signed),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stdout(&o).contains("for the satellite slot, counter 1"),
        "{}",
        stdout(&o)
    );
    // The next signature into the same --out takes the next counter; in place too.
    let o = controller(&[
        "policy",
        "sign",
        "--key",
        s(&key),
        s(&f),
        "--out",
        s(&signed),
    ]);
    assert!(stdout(&o).contains("counter 2"), "{}", stdout(&o));
    let o = controller(&["policy", "sign", "--key", s(&key), s(&signed)]);
    assert!(stdout(&o).contains("counter 3"), "{}", stdout(&o));
    let o = controller(&[
        "policy",
        "sign",
        "--key",
        s(&key),
        s(&signed),
        "--counter",
        "10",
    ]);
    assert!(stdout(&o).contains("counter 10"), "{}", stdout(&o));
    let o = controller(&["policy", "inspect", s(&signed)]);
    let text = stdout(&o);
    assert!(text.contains("format version  3\n"), "{text}");
    assert!(text.contains("satellite slot, counter 10"), "{text}");
    // A signed file still verifies as a policy.
    let o = controller(&["policy", "verify", s(&signed), "--role", "satellite"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = controller(&["policy", "sign", "--key", s(&key), s(&f), "--counter", "0"]);
    assert!(
        stderr(&o).contains("--counter 0 is not allowed"),
        "{}",
        stderr(&o)
    );
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn policy_sign_refuses_bad_key_files_with_clear_errors() {
    let d = dir("bad");
    let keys = d.join("keys");
    assert!(controller(&["keys", "init", "--out", s(&keys)])
        .status
        .success());
    let f = init_policy(&d, "tether");
    let unsigned = std::fs::read(&f).unwrap();
    let refuse = |key: &Path, want: &str| {
        let o = controller(&["policy", "sign", "--key", s(key), s(&f)]);
        assert!(!o.status.success(), "signed with {}", key.display());
        assert!(stderr(&o).contains(want), "want {want:?}: {}", stderr(&o));
        assert_eq!(
            std::fs::read(&f).unwrap(),
            unsigned,
            "the policy is untouched"
        );
    };
    refuse(&d.join("missing.key"), "cannot read key file");
    let junk = d.join("junk.key");
    std::fs::write(&junk, "not a key\n").unwrap();
    std::fs::set_permissions(&junk, std::fs::Permissions::from_mode(0o600)).unwrap();
    refuse(&junk, "is not a ttfs key file");
    let short = d.join("short.key");
    std::fs::write(
        &short,
        format!("ttfs-policy-key ed25519 secret {}\n", "5a".repeat(16)),
    )
    .unwrap();
    std::fs::set_permissions(&short, std::fs::Permissions::from_mode(0o600)).unwrap();
    refuse(
        &short,
        "has 32 hex digits (16 bytes), an Ed25519 secret key has 64",
    );
    refuse(
        &keys.join("policy-signing.pub"),
        "is a public key; signing needs the secret key",
    );
    let open = d.join("open.key");
    std::fs::copy(keys.join("policy-signing.key"), &open).unwrap();
    std::fs::set_permissions(&open, std::fs::Permissions::from_mode(0o644)).unwrap();
    refuse(&open, "others may read (mode 0644)");
    // A controller refuses a secret key as its trusted key, and a broken one.
    let o = controller(&[
        "run",
        "--prefix",
        "ttfs-keys-cli",
        "--trust",
        s(&keys.join("policy-signing.key")),
    ]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--trust: "), "{}", stderr(&o));
    assert!(stderr(&o).contains("is a secret key"), "{}", stderr(&o));
    std::fs::remove_dir_all(&d).unwrap();
}

/// `controller keys reset-counter` forgets a slot's highest counter in the counter state
/// beside the key, says so and logs it; it refuses a damaged state and leaves it as it is.
#[test]
fn keys_reset_counter_forgets_a_slots_counter_and_logs_it() {
    let d = dir("reset");
    let keys = d.join("keys");
    assert!(controller(&["keys", "init", "--out", s(&keys)])
        .status
        .success());
    let public = keys.join("policy-signing.pub");
    let key_hex = std::fs::read_to_string(&public)
        .unwrap()
        .split_whitespace()
        .last()
        .unwrap()
        .to_string();
    let state = keys.join("policy-signing.counters");
    std::fs::write(
        &state,
        format!("ttfs-policy-counters 1 {key_hex}\ntether 5\nsatellite 2\n"),
    )
    .unwrap();
    let o = controller(&[
        "keys",
        "reset-counter",
        "--trust",
        s(&public),
        "--slot",
        "tether",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(
        out.contains(&format!("counter state {}: key ", state.display()))
            && out.contains("tether slot reset from 5 to none"),
        "{out}"
    );
    assert_eq!(
        std::fs::read_to_string(&state).unwrap(),
        format!("ttfs-policy-counters 1 {key_hex}\nsatellite 2\n")
    );
    let log = std::fs::read_to_string(keys.join("policy-signing.counters.log")).unwrap();
    assert!(log.ends_with(" reset tether from 5\n"), "{log}");
    // A damaged state is refused, not written over.
    std::fs::write(&state, "hello\n").unwrap();
    let o = controller(&[
        "keys",
        "reset-counter",
        "--trust",
        s(&public),
        "--slot",
        "all",
    ]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("is damaged (line 1: expected `ttfs-policy-counters 1"),
        "{}",
        stderr(&o)
    );
    assert_eq!(std::fs::read_to_string(&state).unwrap(), "hello\n");
    std::fs::remove_dir_all(&d).unwrap();
}
