//! Puts memory.x where the linker finds it and picks the policy files to embed:
//! `TTFS_TETHER_POLICY` / `TTFS_SATELLITE_POLICY` (a path, or `none` for PD only on that
//! agent), by default the shipped `../policies/tether.policy` and `../policies/satellite.policy`;
//! and the public key the firmware checks their signatures with: `TTFS_TRUST_KEY` (a
//! `controller keys init` public key file), by default none (unsigned policies fly).
use std::path::PathBuf;
use std::{env, fs};

fn main() {
    let out = PathBuf::from(env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    let here = PathBuf::from(env::var_os("CARGO_MANIFEST_DIR").expect("cargo sets it"));
    fs::copy(here.join("memory.x"), out.join("memory.x")).expect("memory.x copied to OUT_DIR");
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rerun-if-changed=memory.x");
    for (var, default, name) in [
        ("TTFS_TETHER_POLICY", "../policies/tether.policy", "TETHER"),
        (
            "TTFS_SATELLITE_POLICY",
            "../policies/satellite.policy",
            "SATELLITE",
        ),
    ] {
        println!("cargo:rerun-if-env-changed={var}");
        let chosen = env::var(var).unwrap_or_else(|_| default.to_string());
        let path = if chosen == "none" {
            let empty = out.join(format!("{name}.none"));
            fs::write(&empty, []).expect("empty policy placeholder written");
            empty
        } else {
            let p = here.join(&chosen);
            let p = fs::canonicalize(&p).unwrap_or_else(|e| {
                panic!(
                    "{var}={chosen}: {} cannot be read ({e}); give a policy file or `none`",
                    p.display()
                )
            });
            println!("cargo:rerun-if-changed={}", p.display());
            p
        };
        println!("cargo:rustc-env=TTFS_{name}_POLICY_FILE={}", path.display());
    }
    println!("cargo:rerun-if-env-changed=TTFS_TRUST_KEY");
    let key_out = out.join("trust.key");
    let key: Vec<u8> = match env::var("TTFS_TRUST_KEY") {
        Err(_) => Vec::new(),
        Ok(v) if v.is_empty() || v == "none" => Vec::new(),
        Ok(v) => {
            let p = here.join(&v);
            println!("cargo:rerun-if-changed={}", p.display());
            let text = fs::read_to_string(&p).unwrap_or_else(|e| {
                panic!("TTFS_TRUST_KEY={v}: {} cannot be read ({e})", p.display())
            });
            let fields: Vec<&str> = text.split_whitespace().collect();
            match fields[..] {
                ["ttfs-policy-key", "ed25519", "public", hex] if hex.len() == 64 => (0..32)
                    .map(|i| {
                        u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).unwrap_or_else(|_| {
                            panic!("TTFS_TRUST_KEY={v}: the key is not hexadecimal")
                        })
                    })
                    .collect(),
                _ => panic!(
                    "TTFS_TRUST_KEY={v}: not a public key file (one line `ttfs-policy-key \
                     ed25519 public <64 hex digits>`, as `controller keys init` writes it)"
                ),
            }
        }
    };
    fs::write(&key_out, key).expect("trust key written to OUT_DIR");
    println!("cargo:rustc-env=TTFS_TRUST_KEY_FILE={}", key_out.display());
}
