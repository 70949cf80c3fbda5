//! The single environment ([`Env`]) and the vector env ([`VectorEnv`]) over
//! `trainer::env::FormationEnv`, with the episode figures `info` reports.
use std::path::PathBuf;

use controller::{Reference, ReferenceParams};
use numpy::{PyArray1, PyArray2, PyReadonlyArray2, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use trainer::env::{length_error, position_error, worst_reward, FormationEnv, LevelKind, Step};
use trainer::rng::Rng;
use trainer::vec_env;

use crate::build::{self, Options};
use crate::guarded;

/// Why an episode ended, by code: `info["termination"]` (the names) and the vector env's
/// `info["termination"]` array (the codes).
pub const TERMINATIONS: [&str; 4] = ["", "tether_limit", "satellite_limit", "diverged"];
/// Why an episode was cut, by code: the episode length, or the scenario's final time t_f.
pub const TRUNCATIONS: [&str; 3] = ["", "episode_steps", "final_time"];

/// The figures of the running episode.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Episode {
    /// Eq. (63)'s ISV so far, sum of |u|^2 dt [m^2/s^3].
    isv: f64,
    /// Largest thrust component |u_k| so far [m/s^2].
    peak_thrust: f64,
}

/// What `info` reports after a step.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Figures {
    /// ||l - l_d|| of the true state [m] (NaN once the state is not finite).
    pub(crate) length_error: f64,
    /// ||r - r^d|| of the true state [m].
    pub(crate) position_error: f64,
    pub(crate) isv: f64,
    pub(crate) peak_thrust: f64,
    /// Index into [`TERMINATIONS`].
    pub(crate) termination: u8,
    /// Index into [`TRUNCATIONS`].
    pub(crate) truncation: u8,
}

impl Figures {
    /// The figures of `env` after `st`, with `ep` brought up to date. The ISV takes the
    /// step's last control period's thrust over all the periods it held (exact when each
    /// decision lasts one period, `action_repeat` 1).
    pub(crate) fn after(
        env: &FormationEnv,
        rp: &ReferenceParams,
        st: &Step,
        ep: &mut Episode,
    ) -> Figures {
        let u2: f64 = st.thrust.iter().map(|v| v * v).sum();
        ep.isv += u2 * env.scenario.dt * st.periods as f64;
        ep.peak_thrust = st.thrust.iter().fold(ep.peak_thrust, |m, v| m.max(v.abs()));
        let (length_error, position_error, finite) = tracking(env, rp);
        // Which of the level's conditions (Eqs. 20-21) ended it; the env decided that it did.
        let termination = if !st.terminated {
            0
        } else if !finite {
            3
        } else {
            match env.kind() {
                LevelKind::Tether => 1,
                LevelKind::Satellite => 2,
                LevelKind::Central if length_error > env.config.tether_limit => 1,
                LevelKind::Central => 2,
            }
        };
        let truncation = if !st.truncated {
            0
        } else if env.steps().0 >= env.scenario.steps {
            2
        } else {
            1
        };
        Figures {
            length_error,
            position_error,
            isv: ep.isv,
            peak_thrust: ep.peak_thrust,
            termination,
            truncation,
        }
    }

    /// The figures at an episode's start.
    pub(crate) fn at_reset(env: &FormationEnv, rp: &ReferenceParams) -> Figures {
        let (length_error, position_error, _) = tracking(env, rp);
        Figures {
            length_error,
            position_error,
            isv: 0.0,
            peak_thrust: 0.0,
            termination: 0,
            truncation: 0,
        }
    }

    fn dict<'py>(&self, py: Python<'py>, env: &FormationEnv) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("t", env.state().t)?;
        d.set_item("length_error", self.length_error)?;
        d.set_item("position_error", self.position_error)?;
        d.set_item("isv", self.isv)?;
        d.set_item("peak_thrust", self.peak_thrust)?;
        d.set_item("termination", name(&TERMINATIONS, self.termination))?;
        d.set_item("truncation", name(&TRUNCATIONS, self.truncation))?;
        Ok(d)
    }
}

fn name(names: &[&'static str], code: u8) -> Option<&'static str> {
    Some(names[code as usize]).filter(|n| !n.is_empty())
}

/// The tracking errors of the true state (length, position) and whether it is finite.
fn tracking(env: &FormationEnv, rp: &ReferenceParams) -> (f64, f64, bool) {
    let s = env.state();
    if !s.is_finite() {
        return (f64::NAN, f64::NAN, false);
    }
    let rf = Reference::at(s.t, rp);
    (length_error(&s, &rf), position_error(&s, &rf), true)
}

/// The actions `a` (of shape `shape`) that `env`'s level takes, the one check of every entry
/// point: `rows` rows of `act_dim` values (`None`: one action, shape `(act_dim,)`), every value
/// finite.
pub(crate) fn actions<'a>(
    env: &FormationEnv,
    a: &'a [f32],
    shape: &[usize],
    rows: Option<usize>,
) -> PyResult<&'a [f32]> {
    let m = env.act_dim();
    let expect = match rows {
        Some(k) => vec![k, m],
        None => vec![m],
    };
    if shape != expect {
        let level = build::level_name(env.kind());
        return Err(PyValueError::new_err(format!(
            "action has shape {shape:?}; the {level} level takes shape {expect:?} (float32 in \
             [0, 1])"
        )));
    }
    if let Some((i, v)) = a.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        let at = if expect.len() == 2 {
            format!("[{}, {}]", i / expect[1], i % expect[1])
        } else {
            format!("[{i}]")
        };
        return Err(PyValueError::new_err(format!(
            "action{at} is {v}; every action value must be finite (in [0, 1])"
        )));
    }
    Ok(a)
}

/// The bounds of `env` as NumPy arrays: Eq. (13) observation min and max, Eq. (14) action
/// min and max.
#[allow(clippy::type_complexity)]
pub(crate) fn bounds<'py>(
    py: Python<'py>,
    env: &FormationEnv,
) -> (
    Bound<'py, PyArray1<f32>>,
    Bound<'py, PyArray1<f32>>,
    Bound<'py, PyArray1<f32>>,
    Bound<'py, PyArray1<f32>>,
) {
    let (a, b, c, d) = env.bounds();
    (
        PyArray1::from_vec(py, a),
        PyArray1::from_vec(py, b),
        PyArray1::from_vec(py, c),
        PyArray1::from_vec(py, d),
    )
}

pub(crate) fn make(level: &str, o: &Options) -> PyResult<FormationEnv> {
    let kind = build::level(level)?;
    let cfg = build::config(kind, o)?;
    build::environment(&cfg, o)
}

/// One environment of a level (`"tether"`, `"satellite"`, `"central"`): `reset(seed)` and
/// `step(action)` of `trainer::env::FormationEnv`, with the episode's figures.
#[pyclass(module = "ttfs._ttfs")]
pub struct Env {
    env: FormationEnv,
    rp: ReferenceParams,
    rng: Rng,
    episode: Episode,
}

#[pymethods]
impl Env {
    #[new]
    #[pyo3(signature = (level, *, config=None, scenario=None, dispersion=None, estimator=None,
        episode_steps=None, law=None, tether_policy=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        level: &str,
        config: Option<PathBuf>,
        scenario: Option<PathBuf>,
        dispersion: Option<PathBuf>,
        estimator: Option<bool>,
        episode_steps: Option<u64>,
        law: Option<String>,
        tether_policy: Option<PathBuf>,
    ) -> PyResult<Env> {
        let o = Options {
            config,
            scenario,
            dispersion,
            estimator,
            episode_steps,
            law,
            tether_policy,
        };
        guarded("building the environment", || {
            let env = make(level, &o)?;
            Ok(Env {
                rp: env.scenario.reference_params(),
                env,
                rng: Rng::seeded(0),
                episode: Episode::default(),
            })
        })
    }

    #[getter]
    fn level(&self) -> &'static str {
        build::level_name(self.env.kind())
    }

    #[getter]
    fn obs_dim(&self) -> usize {
        self.env.obs_dim()
    }

    #[getter]
    fn act_dim(&self) -> usize {
        self.env.act_dim()
    }

    /// The control period [s].
    #[getter]
    fn dt(&self) -> f64 {
        self.env.scenario.dt
    }

    /// Longest episode [control periods].
    #[getter]
    fn episode_steps(&self) -> u64 {
        self.env.config.episode_steps
    }

    /// The output law, `"direct"` or `"gains"`.
    #[getter]
    fn law(&self) -> &'static str {
        self.env.config.law.name()
    }

    /// The worst reward one control period can give at this level with its reward weights
    /// (every term is bounded below; `trainer::env::worst_reward`): a failure bootstrapped
    /// with the worst reward forever (`failure_value = true`) is `gamma * worst_reward / (1 -
    /// gamma)` on the failed step's reward per period.
    #[getter]
    fn worst_reward(&self) -> f64 {
        worst_reward(&self.env.config.rewards, self.env.kind())
    }

    /// The environment's settings (`[env]` of a trainer config) as TOML.
    #[getter]
    fn env_config(&self) -> PyResult<String> {
        toml::to_string(&self.env.config).map_err(|e| PyValueError::new_err(e.to_string()))
    }

    /// (obs_min, obs_max, act_min, act_max): the Eq. (13) observation bounds and Eq. (14)
    /// action ranges of this level, as a policy for it declares them.
    #[allow(clippy::type_complexity)]
    fn bounds<'py>(
        &self,
        py: Python<'py>,
    ) -> (
        Bound<'py, PyArray1<f32>>,
        Bound<'py, PyArray1<f32>>,
        Bound<'py, PyArray1<f32>>,
        Bound<'py, PyArray1<f32>>,
    ) {
        bounds(py, &self.env)
    }

    /// Starts an episode: with `seed`, the env's random stream starts afresh from it
    /// (`trainer::rng::Rng::seeded`), else it goes on. Returns (observation, info).
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<u64>,
    ) -> PyResult<(Bound<'py, PyArray1<f32>>, Bound<'py, PyDict>)> {
        if let Some(s) = seed {
            self.rng = Rng::seeded(s);
        }
        let (env, rng) = (&mut self.env, &mut self.rng);
        let obs = guarded("reset", || {
            py.detach(|| env.try_reset(rng))
                .map_err(|e| PyValueError::new_err(e.to_string()))
        })?;
        self.episode = Episode::default();
        let f = Figures::at_reset(&self.env, &self.rp);
        Ok((PyArray1::from_vec(py, obs), f.dict(py, &self.env)?))
    }

    /// One decision with `action` (float32, shape (act_dim,), in [0, 1]): (observation,
    /// reward, terminated, truncated, info).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: PyReadonlyArrayDyn<'py, f32>,
    ) -> PyResult<(
        Bound<'py, PyArray1<f32>>,
        f64,
        bool,
        bool,
        Bound<'py, PyDict>,
    )> {
        let a = actions(&self.env, action.as_slice()?, action.shape(), None)?;
        let env = &mut self.env;
        let st = guarded("step", || Ok(py.detach(|| env.step(a))))?;
        let f = Figures::after(&self.env, &self.rp, &st, &mut self.episode);
        Ok((
            PyArray1::from_vec(py, st.obs),
            st.reward,
            st.terminated,
            st.truncated,
            f.dict(py, &self.env)?,
        ))
    }
}

/// The Rust env alone, without any of the Python layers: resets `level` with `seed` and steps
/// it with the rows of `actions` until the episode ends or the actions run out. Returns the
/// observations (one more than the steps), rewards, terminated and truncated flags. The
/// package's tests hold the Gymnasium classes and the vector env to it bit for bit.
#[pyfunction]
#[pyo3(signature = (level, seed, actions, *, config=None, scenario=None, dispersion=None,
    estimator=None, episode_steps=None, law=None, tether_policy=None))]
#[allow(clippy::too_many_arguments, clippy::type_complexity)]
fn rollout<'py>(
    py: Python<'py>,
    level: &str,
    seed: u64,
    actions: PyReadonlyArray2<'py, f32>,
    config: Option<PathBuf>,
    scenario: Option<PathBuf>,
    dispersion: Option<PathBuf>,
    estimator: Option<bool>,
    episode_steps: Option<u64>,
    law: Option<String>,
    tether_policy: Option<PathBuf>,
) -> PyResult<(
    Bound<'py, PyArray2<f32>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
)> {
    let o = Options {
        config,
        scenario,
        dispersion,
        estimator,
        episode_steps,
        law,
        tether_policy,
    };
    let mut env = make(level, &o)?;
    let m = env.act_dim();
    let shape = actions.shape();
    let a = self::actions(&env, actions.as_slice()?, shape, Some(shape[0]))?;
    let (obs, rewards, term, trunc) = guarded("rollout", || {
        py.detach(|| {
            let mut rng = Rng::seeded(seed);
            let mut obs = vec![env.try_reset(&mut rng).map_err(|e| e.to_string())?];
            let (mut rewards, mut term, mut trunc) = (vec![], vec![], vec![]);
            for row in a.chunks(m) {
                let st = env.step(row);
                obs.push(st.obs);
                rewards.push(st.reward);
                term.push(st.terminated);
                trunc.push(st.truncated);
                if st.terminated || st.truncated {
                    break;
                }
            }
            Ok::<_, String>((obs, rewards, term, trunc))
        })
        .map_err(PyValueError::new_err)
    })?;
    Ok((
        PyArray2::from_vec2(py, &obs).map_err(|e| PyValueError::new_err(e.to_string()))?,
        PyArray1::from_vec(py, rewards),
        PyArray1::from_vec(py, term),
        PyArray1::from_vec(py, trunc),
    ))
}

/// The pure-Rust reference of the vector env's throughput: `num_envs` lanes of `level`
/// (`trainer::vec_env::VecEnv`) stepped `rounds` times from Rust with uniform random actions
/// (`trainer::rng::Rng`), each lane reset when its episode ends, the GIL released throughout.
/// Returns the environment steps taken (`docs/measurements.md` times it against the
/// vector env stepped from Python).
#[pyfunction]
#[pyo3(signature = (level, num_envs, rounds, seed=0, *, episode_steps=None))]
fn step_rust_lanes(
    py: Python<'_>,
    level: &str,
    num_envs: usize,
    rounds: u64,
    seed: u64,
    episode_steps: Option<u64>,
) -> PyResult<u64> {
    let o = Options {
        episode_steps,
        ..Options::default()
    };
    let env = make(level, &o)?;
    guarded("stepping the lanes", || {
        py.detach(|| {
            let mut vec = vec_env::VecEnv::new(env, num_envs);
            let mut rng = Rng::seeded(seed);
            let (k, m) = (vec.len(), vec.first().act_dim());
            for i in 0..k {
                vec.env_mut(i)
                    .try_reset(&mut rng)
                    .map_err(|e| e.to_string())?;
            }
            for _ in 0..rounds {
                let a: Vec<Vec<f32>> = (0..k)
                    .map(|_| (0..m).map(|_| rng.uniform() as f32).collect())
                    .collect();
                for (i, st) in vec.step(&a).into_iter().enumerate() {
                    if st.terminated || st.truncated {
                        vec.env_mut(i)
                            .try_reset(&mut rng)
                            .map_err(|e| e.to_string())?;
                    }
                }
            }
            Ok::<_, String>(rounds * k as u64)
        })
        .map_err(PyValueError::new_err)
    })
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Env>()?;
    m.add_function(wrap_pyfunction!(rollout, m)?)?;
    m.add_function(wrap_pyfunction!(step_rust_lanes, m)?)?;
    m.add("TERMINATIONS", TERMINATIONS.to_vec())?;
    m.add("TRUNCATIONS", TRUNCATIONS.to_vec())?;
    m.add(
        "SHIPPED_TETHER_POLICY",
        pyo3::types::PyBytes::new(m.py(), build::SHIPPED_TETHER_POLICY),
    )?;
    Ok(())
}
