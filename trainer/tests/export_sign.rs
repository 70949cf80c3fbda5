//! `trainer export --sign KEY`: the exported flight file is signed for its role by the key, with
//! a counter one above the file it replaces; a controller trusting the public key accepts it
//! (the controller's decoder and `controller::keys::Trust`, as `controller run --trust` checks
//! it), one trusting another key refuses it, and the network is the actor's mean head.
use std::path::{Path, PathBuf};
use std::process::Command;

use controller::keys::{init_keys, Trust};
use msgs::policy::{self, Role, TrustError};
use trainer::env::{LevelKind, ObsMode};
use trainer::export::ActorFile;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ttfs-trainer-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The trainer's actor file of the shipped tether policy: its layers, with a log-std head
/// (zeros) under the mean head as the trainer writes it.
fn actor_of_shipped_tether() -> (ActorFile, Vec<f32>) {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../policies/tether.policy");
    let bytes = std::fs::read(p).unwrap();
    let view = policy::decode_for(&bytes, Role::Tether).unwrap();
    let h = view.header();
    let params: Vec<f32> = view.params().collect();
    let shape: Vec<(usize, usize)> = view.layers().map(|(i, o, _)| (i, o)).collect();
    let mut layers = Vec::new();
    let mut at = 0;
    for (k, &(inp, out)) in shape.iter().enumerate() {
        let mut w = params[at..at + inp * out].to_vec();
        at += inp * out;
        let mut b = params[at..at + out].to_vec();
        at += out;
        if k + 1 == shape.len() {
            w.extend(std::iter::repeat_n(0.0, inp * out));
            b.extend(std::iter::repeat_n(0.0, out));
        }
        layers.push((w, b));
    }
    assert_eq!(at, params.len());
    let mut sizes = vec![shape[0].0];
    sizes.extend(shape.iter().map(|&(_, o)| o));
    *sizes.last_mut().unwrap() *= 2;
    let a = ActorFile {
        level: LevelKind::Tether,
        sizes,
        obs_mode: ObsMode::Normalised,
        obs_min: h.obs_min.to_vec(),
        obs_max: h.obs_max.to_vec(),
        act_min: h.act_min.to_vec(),
        act_max: h.act_max.to_vec(),
        seed: 3,
        steps: 1000,
        config_hash: 7,
        plant_hash: 9,
        layers,
        law: view.law(),
    };
    (a, params)
}

fn export(actor: &Path, out: &Path, key: &Path) -> String {
    let o = Command::new(env!("CARGO_BIN_EXE_trainer"))
        .arg("export")
        .arg(actor)
        .arg("--out")
        .arg(out)
        .arg("--sign")
        .arg(key)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(
        o.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    stdout
}

#[test]
fn a_signed_export_flies_under_its_key_only_and_counts_up() {
    let d = tmp("export-sign");
    let (a, params) = actor_of_shipped_tether();
    let actor = d.join("best.actor.json");
    std::fs::write(&actor, serde_json::to_string(&a).unwrap()).unwrap();
    let keys = init_keys(&d.join("keys")).unwrap();
    let other = init_keys(&d.join("other")).unwrap();
    let out = d.join("tether.policy");

    let said = export(&actor, &out, &keys.secret_file);
    let trust = Trust::from_file(&keys.public_file).unwrap();
    assert!(
        said.contains(&format!(
            "signed by key {} for the tether slot, counter 1",
            trust.key_id()
        )),
        "{said}"
    );
    let bytes = std::fs::read(&out).unwrap();
    // The controller's own check of a file before it flies: format, shapes, bounds, behaviour.
    controller::policy_cli::verify(&bytes, Some(Role::Tether)).unwrap();
    let view = policy::decode_for(&bytes, Role::Tether).unwrap();
    assert_eq!(trust.check(&view), Ok(1));
    // The flight network is the actor's mean head: the shipped policy's parameters.
    assert_eq!(view.params().collect::<Vec<_>>(), params);
    assert_eq!(view.header().provenance.seed, 3);
    assert_eq!(view.header().provenance.config_hash, 7);
    // Signed by another key: refused by this controller.
    let foreign = Trust::from_file(&other.public_file).unwrap();
    assert!(matches!(
        foreign.check(&view),
        Err(TrustError::ForeignKey { .. })
    ));
    // Exported again over it: counter 2, so a controller that flew 1 takes it and refuses a
    // replay of 1.
    let first = bytes.clone();
    export(&actor, &out, &keys.secret_file);
    let bytes = std::fs::read(&out).unwrap();
    let view = policy::decode_for(&bytes, Role::Tether).unwrap();
    let mut flying = Trust::from_file(&keys.public_file).unwrap();
    flying.accept(Role::Tether, 1);
    assert_eq!(flying.check(&view), Ok(2));
    flying.accept(Role::Tether, 2);
    let replay = policy::decode_for(&first, Role::Tether).unwrap();
    assert!(matches!(
        flying.check(&replay),
        Err(TrustError::Replayed { .. })
    ));
    let _ = std::fs::remove_dir_all(&d);
}
