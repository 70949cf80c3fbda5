use std::path::PathBuf;

use msgs::policy::{self, KeyId, Role};

use super::file::{ALGORITHM, TAG};
use super::*;

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ttfs-keys-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn a_key_pair_signs_policies_its_public_key_trusts() {
    use std::os::unix::fs::PermissionsExt as _;
    let d = dir("pair");
    let pair = init_keys(&d).unwrap();
    let mode = std::fs::metadata(&pair.secret_file)
        .unwrap()
        .permissions()
        .mode();
    assert_eq!(mode & 0o777, 0o600);
    assert!(init_keys(&d)
        .unwrap_err()
        .to_string()
        .contains("refusing to overwrite"));
    let public = read_key(&pair.public_file, KeyKind::Public).unwrap();
    assert_eq!(public, pair.public);
    let f = crate::policy_cli::init_policy(&crate::policy_cli::InitOptions::new(Role::Tether, 1))
        .unwrap();
    let (signed, s) = sign_file(&f, &pair.secret_file, None, &[]).unwrap();
    assert_eq!((s.role, s.counter), (Role::Tether, 1));
    let view = policy::decode(&signed).unwrap();
    assert_eq!(policy::check_trust(&view, &public, None), Ok(1));
    // The default counter follows the file's own and the output's.
    let (_, s) = sign_file(&signed, &pair.secret_file, None, &[Some(4), None]).unwrap();
    assert_eq!(s.counter, 5);
    let (_, s) = sign_file(&signed, &pair.secret_file, None, &[]).unwrap();
    assert_eq!(s.counter, 2);
    let (_, s) = sign_file(&signed, &pair.secret_file, Some(9), &[Some(20)]).unwrap();
    assert_eq!(s.counter, 9);
    // Each key-file mistake has its own message.
    assert!(read_key(&pair.secret_file, KeyKind::Public)
        .unwrap_err()
        .to_string()
        .contains("is a secret key"));
    assert!(read_key(&pair.public_file, KeyKind::Secret)
        .unwrap_err()
        .to_string()
        .contains("is a public key"));
    std::fs::set_permissions(&pair.secret_file, std::fs::Permissions::from_mode(0o644)).unwrap();
    assert!(read_key(&pair.secret_file, KeyKind::Secret)
        .unwrap_err()
        .to_string()
        .contains("others may read (mode 0644)"));
    let short = d.join("short.pub");
    std::fs::write(
        &short,
        format!("{TAG} {ALGORITHM} public {}\n", "ab".repeat(31)),
    )
    .unwrap();
    assert!(read_key(&short, KeyKind::Public)
        .unwrap_err()
        .to_string()
        .contains("has 62 hex digits (31 bytes)"));
    std::fs::write(&short, "hello\n").unwrap();
    assert!(read_key(&short, KeyKind::Public)
        .unwrap_err()
        .to_string()
        .contains("is not a ttfs key file"));
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn the_highest_counter_outlives_the_run_and_only_an_explicit_reset_lowers_it() {
    let d = dir("counters");
    let pair = init_keys(&d).unwrap();
    let f = crate::policy_cli::init_policy(&crate::policy_cli::InitOptions::new(Role::Tether, 1))
        .unwrap();
    let signed = |c| sign_file(&f, &pair.secret_file, Some(c), &[]).unwrap().0;
    let (p1, p5) = (signed(1), signed(5));
    let (v1, v5) = (policy::decode(&p1).unwrap(), policy::decode(&p5).unwrap());
    // A run accepts counter 5.
    let mut t = Trust::from_file(&pair.public_file).unwrap();
    let state = counter_state_path(&pair.public_file);
    assert_eq!(state, d.join("policy-signing.counters"));
    assert_eq!(t.counter_state(), Some(state.as_path()));
    assert_eq!(t.last(Role::Tether), None);
    assert_eq!(t.check(&v5), Ok(5));
    t.accept(Role::Tether, 5);
    t.save().unwrap();
    // A fresh run refuses counter 1, as a start policy and as a push; not counter 5, nor
    // counter 1 when this run flew it before a restart.
    let fresh = Trust::from_file(&pair.public_file).unwrap();
    assert_eq!(fresh.last(Role::Tether), Some(5));
    assert_eq!(fresh.last(Role::Satellite), None);
    let e = fresh.check_start(&v1, false).unwrap_err();
    assert_eq!(
        e.to_string(),
        format!(
            "policy refused: its signature counter 1 is below 5, the highest tether counter \
             of key {} accepted so far (kept in {}): an older signed policy, refused as a \
             rollback. Fly one signed with a counter of at least 5, or, to fly this one \
             knowingly, reset the slot with `controller keys reset-counter --trust {} \
             --slot tether`",
            fresh.key_id(),
            state.display(),
            pair.public_file.display()
        )
    );
    assert!(matches!(
        fresh.check(&v1),
        Err(policy::TrustError::Replayed { last: 5, .. })
    ));
    assert_eq!(fresh.check_start(&v5, false), Ok(5));
    assert_eq!(fresh.check_start(&v1, true), Ok(1));
    // Saving a lower counter (another controller of the key) keeps the higher one.
    let mut low = Trust::from_file(&pair.public_file).unwrap();
    low.last = [Some(2), Some(3)];
    low.save().unwrap();
    let t = Trust::from_file(&pair.public_file).unwrap();
    assert_eq!(
        (t.last(Role::Tether), t.last(Role::Satellite)),
        (Some(5), Some(3))
    );
    // The reset: said, logged, and counter 1 flies again.
    let r = reset_counter(&pair.public_file, &[Role::Tether]).unwrap();
    assert_eq!(r.reset, [(Role::Tether, Some(5))]);
    assert_eq!(r.log, d.join("policy-signing.counters.log"));
    let log = std::fs::read_to_string(&r.log).unwrap();
    assert!(log.ends_with(" reset tether from 5\n"), "{log}");
    let t = Trust::from_file(&pair.public_file).unwrap();
    assert_eq!(
        (t.last(Role::Tether), t.last(Role::Satellite)),
        (None, Some(3))
    );
    assert_eq!(t.check_start(&v1, false), Ok(1));
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn a_damaged_or_foreign_counter_state_is_refused_and_left_as_it_is() {
    let d = dir("damaged");
    let pair = init_keys(&d).unwrap();
    let state = counter_state_path(&pair.public_file);
    let mut t = Trust::from_file(&pair.public_file).unwrap();
    t.accept(Role::Tether, 4);
    t.save().unwrap();
    let good = std::fs::read_to_string(&state).unwrap();
    let damaged = good.replace("tether 4", "tether four");
    std::fs::write(&state, &damaged).unwrap();
    let e = Trust::from_file(&pair.public_file).unwrap_err();
    assert_eq!(
        e.to_string(),
        format!(
            "the counter state {} is damaged (line 2: \"four\" is not a counter); it is left \
             as it is and nothing was flown: restore it from a backup, or, knowing that \
             older signed policies may then fly again, move it away (a new state starts \
             with no counter)",
            state.display()
        )
    );
    // Neither a save nor a reset writes over it.
    assert!(matches!(
        t.save(),
        Err(CounterStateError::Damaged { line: 2, .. })
    ));
    assert!(matches!(
        reset_counter(&pair.public_file, &Role::ALL),
        Err(ResetError::Counters(CounterStateError::Damaged { .. }))
    ));
    assert_eq!(std::fs::read_to_string(&state).unwrap(), damaged);
    // The counters of another key.
    let other = init_keys(&d.join("other")).unwrap();
    let other_text = std::fs::read_to_string(&other.public_file).unwrap();
    let other_hex = other_text.split_whitespace().last().unwrap();
    let mine_hex = good.split_whitespace().nth(2).unwrap();
    std::fs::write(&state, good.replace(mine_hex, other_hex)).unwrap();
    let e = Trust::from_file(&pair.public_file).unwrap_err().to_string();
    assert!(
        e.contains(&format!(
            "holds the counters of key {}, not of the trusted key {}",
            KeyId::of(&other.public),
            KeyId::of(&pair.public)
        )),
        "{e}"
    );
    std::fs::remove_dir_all(&d).unwrap();
}
