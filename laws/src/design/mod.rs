//! Control design on the plant's model, on the host: the linearisation of
//! [`Plant::derivative`](plant::dynamics::Plant::derivative) about the deployment
//! reference and the LQR gains scheduled on the tether length ([`lqr`]), which the control
//! core flies from its table (`controller::core::lqr`). docs/model.md, "The LQR arm:
//! linearisation and gains", states the model and the choices.

pub mod lqr;
