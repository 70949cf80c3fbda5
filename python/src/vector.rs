//! The vector env ([`VectorEnv`]): K environments of `trainer::vec_env::VecEnv` stepped in
//! Rust lanes, their results in NumPy arrays, with Gymnasium's two autoreset modes.
use std::path::PathBuf;

use controller::ReferenceParams;
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use trainer::rng::Rng;
use trainer::vec_env;

use crate::build::{self, Options};
use crate::envs::{self, Episode, Figures};
use crate::guarded;

/// How a vector env starts a lane's next episode (Gymnasium's `AutoresetMode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Autoreset {
    /// The step after the one that ended the episode resets the lane (its action unused,
    /// reward 0, neither flag set).
    NextStep,
    /// The step that ends the episode resets the lane at once; its final observation is in
    /// `final_obs`.
    SameStep,
}

/// K environments stepped in Rust lanes (`trainer::vec_env::VecEnv`), the GIL released, their
/// observations, rewards, flags and figures written into NumPy arrays made once.
#[pyclass(module = "ttfs._ttfs")]
pub struct VectorEnv {
    envs: vec_env::VecEnv,
    rp: ReferenceParams,
    rngs: Vec<Rng>,
    episodes: Vec<Episode>,
    /// Lanes whose episode ended at the last step (next-step autoreset).
    ended: Vec<bool>,
    autoreset: Autoreset,
    #[pyo3(get)]
    obs: Py<PyArray2<f32>>,
    #[pyo3(get)]
    rewards: Py<PyArray1<f64>>,
    #[pyo3(get)]
    terminated: Py<PyArray1<bool>>,
    #[pyo3(get)]
    truncated: Py<PyArray1<bool>>,
    /// Same-step autoreset: the last observation of each lane whose episode ended in the last
    /// step (the others' rows are stale).
    #[pyo3(get)]
    final_obs: Py<PyArray2<f32>>,
    #[pyo3(get)]
    length_error: Py<PyArray1<f64>>,
    #[pyo3(get)]
    position_error: Py<PyArray1<f64>>,
    #[pyo3(get)]
    isv: Py<PyArray1<f64>>,
    #[pyo3(get)]
    peak_thrust: Py<PyArray1<f64>>,
    /// Codes into `TERMINATIONS`.
    #[pyo3(get)]
    termination: Py<PyArray1<u8>>,
    /// Codes into `TRUNCATIONS`.
    #[pyo3(get)]
    truncation: Py<PyArray1<u8>>,
}

/// Mutable views of a vector env's arrays for one call.
struct Out<'a> {
    obs: &'a mut [f32],
    rewards: &'a mut [f64],
    terminated: &'a mut [bool],
    truncated: &'a mut [bool],
    final_obs: &'a mut [f32],
    length_error: &'a mut [f64],
    position_error: &'a mut [f64],
    isv: &'a mut [f64],
    peak_thrust: &'a mut [f64],
    termination: &'a mut [u8],
    truncation: &'a mut [u8],
}

impl Out<'_> {
    fn figures(&mut self, i: usize, f: &Figures) {
        self.length_error[i] = f.length_error;
        self.position_error[i] = f.position_error;
        self.isv[i] = f.isv;
        self.peak_thrust[i] = f.peak_thrust;
        self.termination[i] = f.termination;
        self.truncation[i] = f.truncation;
    }

    fn flags(&mut self, i: usize, reward: f64, terminated: bool, truncated: bool) {
        self.rewards[i] = reward;
        self.terminated[i] = terminated;
        self.truncated[i] = truncated;
    }
}

/// The lane state a call works on with the GIL released.
struct Lanes<'a> {
    envs: &'a mut vec_env::VecEnv,
    rp: &'a ReferenceParams,
    rngs: &'a mut [Rng],
    episodes: &'a mut [Episode],
    ended: &'a mut [bool],
}

impl Lanes<'_> {
    /// Starts lane `i`'s next episode, its observation into `obs` (row `i`).
    fn reset(&mut self, i: usize, out: &mut Out<'_>) -> Result<(), String> {
        let env = self.envs.env_mut(i);
        let obs = env
            .try_reset(&mut self.rngs[i])
            .map_err(|e| format!("lane {i}: {e}"))?;
        let n = obs.len();
        out.obs[i * n..(i + 1) * n].copy_from_slice(&obs);
        self.episodes[i] = Episode::default();
        self.ended[i] = false;
        out.figures(i, &Figures::at_reset(self.envs.env_mut(i), self.rp));
        Ok(())
    }
}

macro_rules! slice_mut {
    ($arr:expr, $py:expr) => {
        $arr.bind($py).readwrite()
    };
}

#[pymethods]
impl VectorEnv {
    #[new]
    #[pyo3(signature = (level, num_envs, *, autoreset_mode="next_step", config=None,
        scenario=None, dispersion=None, estimator=None, episode_steps=None, law=None,
        tether_policy=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        level: &str,
        num_envs: usize,
        autoreset_mode: &str,
        config: Option<PathBuf>,
        scenario: Option<PathBuf>,
        dispersion: Option<PathBuf>,
        estimator: Option<bool>,
        episode_steps: Option<u64>,
        law: Option<String>,
        tether_policy: Option<PathBuf>,
    ) -> PyResult<VectorEnv> {
        if !(1..=trainer::config::MAX_ENVS).contains(&num_envs) {
            return Err(PyValueError::new_err(format!(
                "num_envs={num_envs}: a vector env steps 1 to {} environments",
                trainer::config::MAX_ENVS
            )));
        }
        let autoreset = match autoreset_mode {
            "next_step" => Autoreset::NextStep,
            "same_step" => Autoreset::SameStep,
            m => {
                return Err(PyValueError::new_err(format!(
                    "autoreset_mode={m:?} is not one the ttfs vector env honours; use \
                     \"next_step\" (Gymnasium's default) or \"same_step\""
                )))
            }
        };
        let o = Options {
            config,
            scenario,
            dispersion,
            estimator,
            episode_steps,
            law,
            tether_policy,
        };
        let env = guarded("building the environment", || envs::make(level, &o))?;
        let (k, n) = (num_envs, env.obs_dim());
        let rp = env.scenario.reference_params();
        let envs = guarded("building the lanes", || {
            Ok(py.detach(|| vec_env::VecEnv::new(env, num_envs)))
        })?;
        let f64s = || PyArray1::<f64>::zeros(py, k, false).unbind();
        Ok(VectorEnv {
            envs,
            rp,
            rngs: (0..k).map(|i| Rng::seeded(i as u64)).collect(),
            episodes: vec![Episode::default(); k],
            ended: vec![false; k],
            autoreset,
            obs: PyArray2::<f32>::zeros(py, [k, n], false).unbind(),
            rewards: f64s(),
            terminated: PyArray1::<bool>::zeros(py, k, false).unbind(),
            truncated: PyArray1::<bool>::zeros(py, k, false).unbind(),
            final_obs: PyArray2::<f32>::zeros(py, [k, n], false).unbind(),
            length_error: f64s(),
            position_error: f64s(),
            isv: f64s(),
            peak_thrust: f64s(),
            termination: PyArray1::<u8>::zeros(py, k, false).unbind(),
            truncation: PyArray1::<u8>::zeros(py, k, false).unbind(),
        })
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.envs.len()
    }

    #[getter]
    fn level(&self) -> &'static str {
        build::level_name(self.envs.first().kind())
    }

    #[getter]
    fn obs_dim(&self) -> usize {
        self.envs.first().obs_dim()
    }

    #[getter]
    fn act_dim(&self) -> usize {
        self.envs.first().act_dim()
    }

    #[getter]
    fn autoreset_mode(&self) -> &'static str {
        match self.autoreset {
            Autoreset::NextStep => "next_step",
            Autoreset::SameStep => "same_step",
        }
    }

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
        envs::bounds(py, self.envs.first())
    }

    /// Starts every lane's episode; with `seeds` (one per lane) each lane's random stream
    /// starts afresh from its seed, else it goes on. The observations are in `obs`.
    #[pyo3(signature = (seeds=None))]
    fn reset(&mut self, py: Python<'_>, seeds: Option<Vec<u64>>) -> PyResult<()> {
        let k = self.envs.len();
        if let Some(s) = &seeds {
            if s.len() != k {
                return Err(PyValueError::new_err(format!(
                    "{} seeds for {k} environments; give one seed per environment",
                    s.len()
                )));
            }
            self.rngs = s.iter().map(|&s| Rng::seeded(s)).collect();
        }
        self.call(py, "reset", |lanes, out| {
            for i in 0..k {
                lanes.reset(i, out)?;
                out.flags(i, 0.0, false, false);
            }
            Ok(())
        })
    }

    /// Steps every lane with its row of `actions` (float32, shape (num_envs, act_dim)). The
    /// results are in `obs`, `rewards`, `terminated`, `truncated` and the figures' arrays.
    fn step(&mut self, py: Python<'_>, actions: PyReadonlyArray2<'_, f32>) -> PyResult<()> {
        let (k, m) = (self.envs.len(), self.envs.first().act_dim());
        let a = envs::actions(
            self.envs.first(),
            actions.as_slice()?,
            actions.shape(),
            Some(k),
        )?;
        let autoreset = self.autoreset;
        self.call(py, "step", |lanes, out| {
            for i in 0..k {
                if autoreset == Autoreset::NextStep && lanes.ended[i] {
                    lanes.reset(i, out)?;
                    out.flags(i, 0.0, false, false);
                    continue;
                }
                let st = lanes.envs.env_mut(i).step(&a[i * m..(i + 1) * m]);
                let f =
                    Figures::after(lanes.envs.env_mut(i), lanes.rp, &st, &mut lanes.episodes[i]);
                out.flags(i, st.reward, st.terminated, st.truncated);
                let n = st.obs.len();
                let done = st.terminated || st.truncated;
                match (done, autoreset) {
                    (true, Autoreset::SameStep) => {
                        out.final_obs[i * n..(i + 1) * n].copy_from_slice(&st.obs);
                        lanes.reset(i, out)?;
                    }
                    _ => {
                        out.obs[i * n..(i + 1) * n].copy_from_slice(&st.obs);
                        lanes.ended[i] = done;
                    }
                }
                // The ended episode's figures (a same-step reset does not clear them).
                out.figures(i, &f);
            }
            Ok(())
        })
    }
}

impl VectorEnv {
    /// Runs `f` on the lanes and the arrays with the GIL released.
    fn call(
        &mut self,
        py: Python<'_>,
        what: &str,
        f: impl FnOnce(&mut Lanes<'_>, &mut Out<'_>) -> Result<(), String> + Send,
    ) -> PyResult<()> {
        let mut obs = slice_mut!(self.obs, py);
        let mut rewards = slice_mut!(self.rewards, py);
        let mut terminated = slice_mut!(self.terminated, py);
        let mut truncated = slice_mut!(self.truncated, py);
        let mut final_obs = slice_mut!(self.final_obs, py);
        let mut length_error = slice_mut!(self.length_error, py);
        let mut position_error = slice_mut!(self.position_error, py);
        let mut isv = slice_mut!(self.isv, py);
        let mut peak_thrust = slice_mut!(self.peak_thrust, py);
        let mut termination = slice_mut!(self.termination, py);
        let mut truncation = slice_mut!(self.truncation, py);
        let mut out = Out {
            obs: obs.as_slice_mut()?,
            rewards: rewards.as_slice_mut()?,
            terminated: terminated.as_slice_mut()?,
            truncated: truncated.as_slice_mut()?,
            final_obs: final_obs.as_slice_mut()?,
            length_error: length_error.as_slice_mut()?,
            position_error: position_error.as_slice_mut()?,
            isv: isv.as_slice_mut()?,
            peak_thrust: peak_thrust.as_slice_mut()?,
            termination: termination.as_slice_mut()?,
            truncation: truncation.as_slice_mut()?,
        };
        let mut lanes = Lanes {
            envs: &mut self.envs,
            rp: &self.rp,
            rngs: &mut self.rngs,
            episodes: &mut self.episodes,
            ended: &mut self.ended,
        };
        guarded(what, || {
            py.detach(|| f(&mut lanes, &mut out))
                .map_err(PyValueError::new_err)
        })
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<VectorEnv>()
}
