//! How a dispersed key is drawn: uniform, normal or a choice, from a seeded stream.
use rand::RngCore;
use rand_chacha::ChaCha8Rng;
use serde::Deserialize;
use toml::Value;

use crate::{invalid, CampaignError};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawDist {
    uniform: Option<[f64; 2]>,
    normal: Option<[f64; 2]>,
    choice: Option<Vec<Value>>,
}

/// How one dispersed key is drawn.
#[derive(Debug, Clone, PartialEq)]
pub enum Dist {
    /// Uniform on [lo, hi].
    Uniform(f64, f64),
    /// Gaussian with mean and standard deviation.
    Normal(f64, f64),
    /// One of the values, each equally likely.
    Choice(Vec<Value>),
}

impl Dist {
    pub(super) fn draw(&self, rng: &mut ChaCha8Rng) -> Value {
        match self {
            Dist::Uniform(lo, hi) => Value::Float(lo + (hi - lo) * unit(rng)),
            Dist::Normal(mean, sd) => {
                let u1 = 1.0 - unit(rng);
                let u2 = unit(rng);
                let z = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
                Value::Float(mean + sd * z)
            }
            Dist::Choice(v) => {
                let i = ((unit(rng) * v.len() as f64) as usize).min(v.len() - 1);
                v[i].clone()
            }
        }
    }

    /// The values a valid key must accept: both ends of a uniform, every choice, the mean and
    /// +-3 standard deviations of a normal.
    pub(super) fn probes(&self) -> Vec<Value> {
        match self {
            Dist::Uniform(lo, hi) => vec![Value::Float(*lo), Value::Float(*hi)],
            Dist::Normal(m, s) => vec![
                Value::Float(*m),
                Value::Float(m - 3.0 * s),
                Value::Float(m + 3.0 * s),
            ],
            Dist::Choice(v) => v.clone(),
        }
    }

    /// As the spec writes it, for messages.
    pub fn shown(&self) -> String {
        match self {
            Dist::Uniform(a, b) => format!("{{ uniform = [{a}, {b}] }}"),
            Dist::Normal(a, b) => format!("{{ normal = [{a}, {b}] }}"),
            Dist::Choice(v) => format!(
                "{{ choice = [{}] }}",
                v.iter()
                    .map(|x| x.to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        }
    }
}

/// A uniform draw in [0, 1) with 53 random bits.
pub(super) fn unit(rng: &mut ChaCha8Rng) -> f64 {
    (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// The checked distribution of key `k`.
pub(super) fn dist_of(k: &str, d: RawDist) -> Result<Dist, CampaignError> {
    Ok(match (d.uniform, d.normal, d.choice) {
        (Some([lo, hi]), None, None) => {
            if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                return Err(invalid(
                    k,
                    format!("uniform = [{lo}, {hi}]: needs finite bounds with lo <= hi"),
                ));
            }
            Dist::Uniform(lo, hi)
        }
        (None, Some([m, s]), None) => {
            if !(m.is_finite() && s.is_finite() && s >= 0.0) {
                return Err(invalid(
                        k,
                        format!("normal = [{m}, {s}]: needs a finite mean and a finite standard deviation >= 0"),
                    ));
            }
            Dist::Normal(m, s)
        }
        (None, None, Some(v)) if !v.is_empty() => Dist::Choice(v),
        _ => {
            return Err(invalid(
                k,
                "needs exactly one of { uniform = [lo, hi] }, { normal = [mean, sd] }, \
                     { choice = [v, ..] } (non-empty)",
            ))
        }
    })
}
