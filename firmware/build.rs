//! Puts memory.x where the linker finds it and picks the policy files to embed:
//! `TTFS_TETHER_POLICY` / `TTFS_SATELLITE_POLICY` (a path, or `none` for PD only on that
//! agent), by default the shipped `../policies/tether.policy` and `../policies/satellite.policy`.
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
}
