//! Flight `.policy` files from Python: read and inspect one (its signature included), verify it
//! as the controller does, run the controller's own forward on it, sign it, and write one from
//! NumPy weights. The format and every check are `msgs::policy`'s and the controller's.
use std::path::PathBuf;

use controller::core::policy::{SatelliteMlp, TetherMlp};
use controller::keys::{self, KeyKind};
use msgs::policy::{self, Activation, Law, PolicyHeader, Provenance, Role};
use numpy::{
    PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods,
};
use plant_sim::closed_loop::runlog::{self, REFERENCE_FIELDS};
use pyo3::exceptions::{PyFileNotFoundError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyList};

use crate::guarded;

fn role(name: &str) -> PyResult<Role> {
    Role::from_name(name).ok_or_else(|| {
        PyValueError::new_err(format!(
            "role {name:?} is not a policy role; use \"tether\" or \"satellite\""
        ))
    })
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// The bytes of the policy file at `path`, with a missing file as a `FileNotFoundError`.
#[pyfunction]
fn read_policy_bytes<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyBytes>> {
    if !path.is_file() {
        return Err(PyFileNotFoundError::new_err(format!(
            "{:?}: no such policy file",
            path.display().to_string()
        )));
    }
    let bytes = controller::policy_cli::read_policy_file(&path)
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(PyBytes::new(py, &bytes))
}

/// Everything in a policy file, decoded and checked by the format (`msgs::policy::decode`):
/// role, version, hash, law, layers, bounds, provenance, signature block (not verified) and
/// the weights, per layer `(W [out, in], b [out])`.
#[pyfunction]
fn decode_policy<'py>(py: Python<'py>, data: &[u8]) -> PyResult<Bound<'py, PyDict>> {
    let v = policy::decode(data).map_err(|e| PyValueError::new_err(e.to_string()))?;
    let h = v.header();
    let d = PyDict::new(py);
    d.set_item("role", v.role().name())?;
    d.set_item("version", v.version())?;
    d.set_item("hash", v.hash())?;
    d.set_item("law", v.law().name())?;
    let layers = PyList::empty(py);
    let mut params = v.params();
    for (inputs, outputs, activation) in v.layers() {
        let w: Vec<f32> = params.by_ref().take(inputs * outputs).collect();
        let b: Vec<f32> = params.by_ref().take(outputs).collect();
        let w = PyArray1::from_vec(py, w).reshape([outputs, inputs])?;
        layers.append((w, PyArray1::from_vec(py, b), activation.name()))?;
    }
    d.set_item("layers", layers)?;
    d.set_item("obs_min", PyArray1::from_slice(py, &h.obs_min))?;
    d.set_item("obs_max", PyArray1::from_slice(py, &h.obs_max))?;
    d.set_item("act_min", PyArray1::from_slice(py, &h.act_min))?;
    d.set_item("act_max", PyArray1::from_slice(py, &h.act_max))?;
    let p = &h.provenance;
    let prov = PyDict::new(py);
    prov.set_item("trainer_version", p.trainer_version.as_str())?;
    prov.set_item("config_hash", p.config_hash)?;
    prov.set_item("seed", p.seed)?;
    prov.set_item("steps", p.steps)?;
    prov.set_item("plant_params_hash", p.plant_params_hash)?;
    d.set_item("provenance", prov)?;
    match v.envelope() {
        Some(e) => {
            let s = PyDict::new(py);
            s.set_item("role", e.role().name())?;
            s.set_item("counter", e.counter())?;
            s.set_item("key_id", e.signer_id().to_string())?;
            s.set_item("signer", hex(e.signer()))?;
            d.set_item("signature", s)?;
        }
        None => d.set_item("signature", py.None())?,
    }
    d.set_item(
        "description",
        controller::policy_cli::describe(&v, data.len()),
    )?;
    Ok(d)
}

/// What `controller policy verify` checks (the whole format, the role if given, the load into
/// the controller's network) and, with `trusted_key` (a public key file of `controller keys
/// init`), the signature as `controller run --trust` checks it. Returns (role, hash,
/// signature verified).
#[pyfunction]
#[pyo3(signature = (data, role=None, trusted_key=None))]
fn verify_policy(
    data: &[u8],
    role: Option<&str>,
    trusted_key: Option<PathBuf>,
) -> PyResult<(&'static str, u32, bool)> {
    let expected = role.map(self::role).transpose()?;
    guarded("verifying the policy", || {
        let (r, hash) = controller::policy_cli::verify(data, expected).map_err(|e| {
            PyValueError::new_err(format!("the controller refuses the policy: {e}"))
        })?;
        let Some(key) = trusted_key else {
            return Ok((r.name(), hash, false));
        };
        if !key.is_file() {
            return Err(PyFileNotFoundError::new_err(format!(
                "trusted_key={:?}: no such key file; give the public key file `controller keys \
                 init` wrote",
                key.display().to_string()
            )));
        }
        let trusted = keys::read_key(&key, KeyKind::Public)
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        let v = policy::decode(data).map_err(|e| PyValueError::new_err(e.to_string()))?;
        let e = v.envelope().ok_or_else(|| {
            PyValueError::new_err(
                "the policy is not signed; sign it (`controller policy sign` or \
                 ttfs.Policy.sign) for a controller that trusts a key",
            )
        })?;
        e.verify(&trusted)
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok((r.name(), hash, true))
    })
}

/// A new signing key pair in `dir` (`controller keys init --out DIR`): (secret file, public
/// file).
#[pyfunction]
fn init_keys(dir: PathBuf) -> PyResult<(PathBuf, PathBuf)> {
    let k = keys::init_keys(&dir).map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok((k.secret_file, k.public_file))
}

/// `data` signed with the secret key file `key` for its role, with `counter` (default: one
/// above the file's own, else 1), as `controller policy sign` signs it.
#[pyfunction]
#[pyo3(signature = (data, key, counter=None))]
fn sign_policy<'py>(
    py: Python<'py>,
    data: &[u8],
    key: PathBuf,
    counter: Option<u64>,
) -> PyResult<Bound<'py, PyBytes>> {
    if !key.is_file() {
        return Err(PyFileNotFoundError::new_err(format!(
            "key={:?}: no such key file; give the secret key file `controller keys init` wrote",
            key.display().to_string()
        )));
    }
    let (signed, _) = keys::sign_file(data, &key, counter, &[])
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(PyBytes::new(py, &signed))
}

/// The flight file of an MLP given as NumPy layers `(W [out, in] float32, b [out] float32)`:
/// `hidden_activation` after each hidden layer, tanh after the last, whose outputs `y` the
/// controller maps to an action in [0, 1] as `(y + 1) / 2` and then to the law's outputs by
/// Eq. (14) (`act_min` at 0, `act_max` at 1). The observation is normalised by Eq. (13) with
/// `obs_min` and `obs_max` before the first layer. Checked by the controller's loader before it
/// is returned.
#[pyfunction]
#[pyo3(signature = (role, layers, obs_min, obs_max, act_min, act_max, *, law="direct",
    hidden_activation="relu", seed=0, steps=0, config_hash=0, plant_params_hash=0,
    trainer_version="ttfs (Python)"))]
#[allow(clippy::too_many_arguments)]
fn encode_policy<'py>(
    py: Python<'py>,
    role: &str,
    layers: Vec<(PyReadonlyArray2<'py, f32>, PyReadonlyArray1<'py, f32>)>,
    obs_min: PyReadonlyArray1<'py, f32>,
    obs_max: PyReadonlyArray1<'py, f32>,
    act_min: PyReadonlyArray1<'py, f32>,
    act_max: PyReadonlyArray1<'py, f32>,
    law: &str,
    hidden_activation: &str,
    seed: u64,
    steps: u64,
    config_hash: u64,
    plant_params_hash: u64,
    trainer_version: &str,
) -> PyResult<Bound<'py, PyBytes>> {
    let r = self::role(role)?;
    let bad = |m: String| Err(PyValueError::new_err(m));
    let law = Law::from_name(law).ok_or_else(|| {
        PyValueError::new_err(format!(
            "law={law:?} is not an output law; use \"direct\" or \"gains\""
        ))
    })?;
    let activation = [Activation::Relu, Activation::Tanh, Activation::Identity]
        .into_iter()
        .find(|a| a.name() == hidden_activation)
        .ok_or_else(|| {
            PyValueError::new_err(format!(
                "hidden_activation={hidden_activation:?}; use \"relu\", \"tanh\" or \"identity\""
            ))
        })?;
    if layers.is_empty() {
        return bad("layers is empty; give the MLP's (W, b) pairs, input layer first".into());
    }
    let (obs_dim, act_dim) = (r.obs_dim(), r.act_dim());
    let mut inputs = obs_dim;
    let mut hidden = Vec::new();
    let mut params = Vec::new();
    for (i, (w, b)) in layers.iter().enumerate() {
        let (ws, bs) = (w.shape(), b.shape());
        if ws[1] != inputs {
            return bad(if i == 0 {
                format!(
                    "layer 0 takes {} inputs; a {r} policy observes {obs_dim} values \
                     (sizes {} -> {act_dim}): this network is not for the {r} level",
                    ws[1], ws[1]
                )
            } else {
                format!(
                    "layer {i} takes {} inputs; layer {} gives {inputs}",
                    ws[1],
                    i - 1
                )
            });
        }
        if bs[0] != ws[0] {
            return bad(format!(
                "layer {i}: W has {} outputs, b has {} values",
                ws[0], bs[0]
            ));
        }
        if i + 1 < layers.len() {
            hidden.push(ws[0]);
        } else if ws[0] != act_dim {
            return bad(format!(
                "the last layer gives {} outputs; a {r} policy acts with {act_dim} (sizes \
                 {obs_dim} -> {act_dim}): this network is not for the {r} level",
                ws[0]
            ));
        }
        inputs = ws[0];
        params.extend(w.as_array().iter().copied());
        params.extend(b.as_array().iter().copied());
    }
    for (name, v, n) in [
        ("obs_min", &obs_min, obs_dim),
        ("obs_max", &obs_max, obs_dim),
        ("act_min", &act_min, act_dim),
        ("act_max", &act_max, act_dim),
    ] {
        if v.len() != n {
            return bad(format!(
                "{name} has {} values; a {r} policy has {n}",
                v.len()
            ));
        }
    }
    let vec = |a: &PyReadonlyArray1<'py, f32>| a.as_array().to_vec();
    let mut version = heapless::String::<64>::new();
    for c in trainer_version.chars() {
        if version.push(c).is_err() {
            break;
        }
    }
    let prov = Provenance {
        trainer_version: version,
        config_hash,
        seed,
        steps,
        plant_params_hash,
    };
    let header = PolicyHeader::mlp(
        r,
        &hidden,
        activation,
        (&vec(&obs_min), &vec(&obs_max)),
        (&vec(&act_min), &vec(&act_max)),
        prov,
    )
    .map_err(|e| PyValueError::new_err(e.to_string()))?
    .with_law(law);
    let bytes =
        policy::encode(&header, &params).map_err(|e| PyValueError::new_err(e.to_string()))?;
    controller::policy_cli::verify(&bytes, Some(r))
        .map_err(|e| PyValueError::new_err(format!("the controller refuses the policy: {e}")))?;
    Ok(PyBytes::new(py, &bytes))
}

/// The controller's own forward (`controller::core::policy`, the kernel that flies) of the
/// policy `data` on each row of `obs` (normalised observations, float32 [n, obs_dim]): the mean
/// actions in [0, 1], float32 [n, act_dim].
#[pyfunction]
fn policy_forward<'py>(
    py: Python<'py>,
    data: &[u8],
    obs: PyReadonlyArray2<'py, f32>,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let v = policy::decode(data).map_err(|e| PyValueError::new_err(e.to_string()))?;
    let r = v.role();
    let (n, m) = (v.observation().dim(r), r.act_dim());
    let shape = obs.shape();
    if shape[1] != n {
        return Err(PyValueError::new_err(format!(
            "observations have {} values each; a {r} policy observes {n}",
            shape[1]
        )));
    }
    let rows = obs.as_array().to_owned();
    let flat: Vec<f32> = rows.iter().copied().collect();
    let out = guarded("the forward", || {
        let err = |e: controller::core::policy::LoadError| PyValueError::new_err(e.to_string());
        let mut out = Vec::with_capacity(shape[0] * m);
        match r {
            Role::Tether => {
                let mut net = TetherMlp::boxed();
                net.load(&v).map_err(err)?;
                for o in flat.chunks(n) {
                    out.extend(net.forward(o.try_into().expect("18 values")));
                }
            }
            Role::Satellite => {
                let mut net = SatelliteMlp::boxed();
                net.load(&v).map_err(err)?;
                for o in flat.chunks(n) {
                    // The observation's values at the front of the network's input array.
                    let mut x = [0.0f32; controller::core::normalise::SATELLITE_OBS_MAX];
                    x[..n].copy_from_slice(o);
                    out.extend(net.forward(&x));
                }
            }
        }
        Ok(out)
    })?;
    PyArray1::from_vec(py, out).reshape([shape[0], m])
}

/// The controller's own Eq. (13) observation of each control period, as it forms it each
/// period (`controller::core::normalise`, normalised by the policy `data`'s bounds as the
/// loaded network holds them): `states` float64 [n, 18] in `msgs::State`'s layout (`x1` ..
/// `l13dot`: a run log's `/measurement`, or `/estimate` with the navigation filter on) against
/// the reference in the same row of `references` (float64 [n, 14]: `ld`, `ldot_d`, `x1` ..
/// `y3`, `vx1` .. `vy3`, the run log's `/reference`). Returns float32 [n, obs_dim], what the
/// forward takes.
#[pyfunction]
fn policy_observations<'py>(
    py: Python<'py>,
    data: &[u8],
    states: PyReadonlyArray2<'py, f64>,
    references: PyReadonlyArray2<'py, f64>,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    use controller::core::normalise::{satellite_policy_observation, tether_observation};
    use controller::core::reference::{Deviation, Reference};

    let v = policy::decode(data).map_err(|e| PyValueError::new_err(e.to_string()))?;
    if v.observation() != policy::Observation::Standard {
        return Err(PyValueError::new_err(format!(
            "the policy observes `{}`: the navigation filter's estimated disturbance, which \
             states and references alone do not give; observations() builds the standard \
             observation only (fly the policy in a simulation instead)",
            v.observation()
        )));
    }
    let (s, q) = (states.as_array(), references.as_array());
    if s.ncols() != msgs::STATE_DIM || q.ncols() != REFERENCE_FIELDS.len() || s.nrows() != q.nrows()
    {
        return Err(PyValueError::new_err(format!(
            "states have shape {:?} and references {:?}; give states as [n, {}] (x1 .. l13dot) \
             and references as [n, {}] (ld, ldot_d, x1 .. y3, vx1 .. vy3), one row per control \
             period",
            s.shape(),
            q.shape(),
            msgs::STATE_DIM,
            REFERENCE_FIELDS.len()
        )));
    }
    for (what, a, names) in [
        ("states", &s, runlog::state_fields()),
        ("references", &q, &REFERENCE_FIELDS[..]),
    ] {
        if let Some(((i, k), x)) = a.indexed_iter().find(|(_, x)| !x.is_finite()) {
            return Err(PyValueError::new_err(format!(
                "{what}[{i}, {k}] ({}) is {x}; every value must be finite (drop the periods \
                 the log has no value for)",
                names[k]
            )));
        }
    }
    let rows: Vec<(msgs::State, Reference)> = s
        .rows()
        .into_iter()
        .zip(q.rows())
        .enumerate()
        .map(|(i, (y, r))| {
            let rf = Reference {
                l: r[0],
                ldot: r[1],
                r: core::array::from_fn(|k| r[2 + k]),
                v: core::array::from_fn(|k| r[8 + k]),
            };
            let y = core::array::from_fn(|k| y[k]);
            (msgs::State::new(i as u64, 0.0, y), rf)
        })
        .collect();
    let n = v.role().obs_dim();
    let out = guarded("the observations", || {
        let err = |e: controller::core::policy::LoadError| PyValueError::new_err(e.to_string());
        let mut out = Vec::with_capacity(rows.len() * n);
        match v.role() {
            Role::Tether => {
                let mut net = TetherMlp::boxed();
                net.load(&v).map_err(err)?;
                for (st, rf) in &rows {
                    let d = Deviation::of(st, rf);
                    out.extend(tether_observation(st, rf, &d, net.obs_bounds()));
                }
            }
            Role::Satellite => {
                let mut net = SatelliteMlp::boxed();
                net.load(&v).map_err(err)?;
                for (st, rf) in &rows {
                    let d = Deviation::of(st, rf);
                    let (o, b) = (net.observation(), [0.0; policy::DISTURBANCE_DIM]);
                    let x = satellite_policy_observation(st, rf, &d, o, &b, net.obs_bounds());
                    out.extend_from_slice(&x[..net.obs_len()]);
                }
            }
        }
        Ok(out)
    })?;
    PyArray1::from_vec(py, out).reshape([rows.len(), n])
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(read_policy_bytes, m)?)?;
    m.add_function(wrap_pyfunction!(decode_policy, m)?)?;
    m.add_function(wrap_pyfunction!(verify_policy, m)?)?;
    m.add_function(wrap_pyfunction!(init_keys, m)?)?;
    m.add_function(wrap_pyfunction!(sign_policy, m)?)?;
    m.add_function(wrap_pyfunction!(encode_policy, m)?)?;
    m.add_function(wrap_pyfunction!(policy_forward, m)?)?;
    m.add_function(wrap_pyfunction!(policy_observations, m)?)?;
    m.add("STATE_FIELDS", runlog::state_fields().to_vec())?;
    m.add("REFERENCE_FIELDS", REFERENCE_FIELDS.to_vec())?;
    Ok(())
}
