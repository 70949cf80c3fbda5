//! Fuzzes the policy decoder and the controller's load (behavioural check included): any byte
//! string must be refused with an error or accepted as a policy whose forward is finite and in
//! [0, 1]; never a panic, never an out-of-bounds access.
#![no_main]

use controller_core::policy::{canned_observation, canned_observation_of, SatelliteMlp, TetherMlp};
use libfuzzer_sys::fuzz_target;
use msgs::policy::{self, decode, Role};

fuzz_target!(|data: &[u8]| {
    check(data);
    // The same bytes with the length field and CRC made consistent, so mutations reach the
    // body parser and the validation behind the CRC check.
    if data.len() >= policy::MIN_FILE_LEN {
        let mut fixed = data.to_vec();
        let n = fixed.len();
        fixed[10..14].copy_from_slice(&(n as u32).to_le_bytes());
        let crc = policy::crc32(&fixed[..n - policy::CRC_LEN]);
        fixed[n - policy::CRC_LEN..].copy_from_slice(&crc.to_le_bytes());
        check(&fixed);
    }
});

fn check(data: &[u8]) {
    let Ok(view) = decode(data) else { return };
    match view.role() {
        Role::Tether => {
            let mut m = TetherMlp::boxed();
            if m.load(&view).is_ok() {
                let y = m.forward(&canned_observation::<18>(0));
                assert!(y.iter().all(|v| v.is_finite() && (0.0..=1.0).contains(v)));
            }
        }
        Role::Satellite => {
            let mut m = SatelliteMlp::boxed();
            if m.load(&view).is_ok() {
                let y = m.forward(&canned_observation_of::<42>(0, m.obs_len()));
                assert!(y.iter().all(|v| v.is_finite() && (0.0..=1.0).contains(v)));
            }
        }
    }
}
