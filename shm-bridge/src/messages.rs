//! The messages between the plant and the controller: `#[repr(C)]`, fixed size, plain data
//! (docs/formats.md gives every field's offset, for monitors in other languages). They do
//! not depend on how they travel: iceoryx2 shares them as they are; a byte link frames them.
//!
//! Every message carries the run id of the plant that started the run, so a message of
//! another run (a second plant or node on the same service, a stale one) is told apart and
//! dropped.

use controller::controller::MAX_SPEED_STEPS;
use controller::guidance::MAX_WAYPOINTS;
use controller::{ControllerConfig, ParamSet, Real, StepOutput};
use iceoryx2::prelude::ZeroCopySend;

/// The codes of `StateMsg::status` (`STATE_RUN`, `STATE_END`: the run is over, the node
/// exits), `CommandMsg::kind` (`COMMAND_STEP`, `COMMAND_READY`: the node has the run's
/// configuration and listens for its states, `seq` 0 and the command fields unused;
/// `COMMAND_REFUSED`: the node cannot build a controller from the configuration in its
/// float type and leaves, its stderr says why), `CommandMsg::status` (`step_status_code`)
/// and the protocol number a node's READY carries: one set for every link, defined once in
/// [`wire`].
pub use wire::{
    step_status_code, COMMAND_READY, COMMAND_REFUSED, COMMAND_STEP, PROTOCOL, STATE_END, STATE_RUN,
};

/// Plant -> controller: the measured state at tick `seq`.
#[repr(C)]
#[derive(ZeroCopySend, Clone, Copy, Debug, Default, PartialEq)]
#[type_name("mbd_ship::StateMsg")]
pub struct StateMsg {
    /// The run (see [`ConfigMsg::run_id`]).
    pub run_id: u64,
    /// The tick, from 0.
    pub seq: u64,
    /// Simulated time, s.
    pub t: f64,
    /// x, y (m, NED), psi (rad), u, v (m/s), r (rad/s).
    pub state: [f64; 6],
    /// CLOCK_MONOTONIC when the plant sent it, ns ([`crate::clock::monotonic_ns`]).
    pub sent_ns: u64,
    /// [`STATE_RUN`] or [`STATE_END`].
    pub status: u32,
    /// Zero.
    pub _reserved: u32,
}

/// Controller -> plant: the command answering state `seq`, with the telemetry the plant
/// logs in trajectory.csv.
#[repr(C)]
#[derive(ZeroCopySend, Clone, Copy, Debug, Default, PartialEq)]
#[type_name("mbd_ship::CommandMsg")]
pub struct CommandMsg {
    /// The run it answers (the node copies it from the configuration).
    pub run_id: u64,
    /// The state it answers.
    pub seq: u64,
    pub t: f64,
    pub tau_x: f64,
    pub tau_z: f64,
    pub psi_d: f64,
    pub u_d: f64,
    pub y_e: f64,
    pub pc: f64,
    pub leg: u32,
    pub waypoints_reached: u32,
    pub qp_iter_heading: u16,
    pub qp_iter_surge: u16,
    /// `step_status_code` of the controller's status.
    pub status: u32,
    /// 32 or 64: the controller's float type.
    pub precision_bits: u32,
    /// [`COMMAND_STEP`], [`COMMAND_READY`] or [`COMMAND_REFUSED`].
    pub kind: u32,
    /// Wall time of `Controller::step` in the node, ns.
    pub step_ns: u64,
    /// CLOCK_MONOTONIC when the node sent it, ns: the plant counts a deadline miss from it.
    pub sent_ns: u64,
    /// The node's process id.
    pub node_pid: u32,
    /// In a READY (or REFUSED): the node's [`wire::PROTOCOL`]; 0 otherwise.
    pub protocol: u32,
}

impl CommandMsg {
    /// The message for a controller step.
    pub fn from_step<T: Real>(run_id: u64, seq: u64, t: f64, out: &StepOutput<T>, step_ns: u64) -> Self {
        let tm = &out.telemetry;
        CommandMsg {
            run_id,
            seq,
            t,
            tau_x: out.command.tau_x.as_f64(),
            tau_z: out.command.tau_z.as_f64(),
            psi_d: tm.guidance.psi_d.as_f64(),
            u_d: tm.u_d.as_f64(),
            y_e: tm.guidance.y_e.as_f64(),
            pc: tm.pc.as_f64(),
            leg: tm.guidance.leg as u32,
            waypoints_reached: tm.waypoints_reached as u32,
            qp_iter_heading: tm.heading_qp.iterations,
            qp_iter_surge: tm.surge_qp.iterations,
            status: step_status_code(out.status),
            precision_bits: (core::mem::size_of::<T>() * 8) as u32,
            kind: COMMAND_STEP,
            step_ns,
            sent_ns: 0,
            node_pid: std::process::id(),
            protocol: 0,
        }
    }

    /// The handshake of a node that has run `run_id`'s configuration.
    pub fn ready(run_id: u64, precision_bits: u32) -> Self {
        CommandMsg {
            run_id,
            kind: COMMAND_READY,
            precision_bits,
            node_pid: std::process::id(),
            protocol: wire::PROTOCOL,
            ..CommandMsg::default()
        }
    }

    /// The answer of a node that cannot serve run `run_id` with its configuration.
    pub fn refused(run_id: u64, precision_bits: u32) -> Self {
        CommandMsg {
            kind: COMMAND_REFUSED,
            ..CommandMsg::ready(run_id, precision_bits)
        }
    }
}

/// Plant -> controller, once per run (history 1, so a late or restarted node gets it): the
/// controller configuration of the scenario.
#[repr(C)]
#[derive(ZeroCopySend, Clone, Copy, Debug, PartialEq)]
#[type_name("mbd_ship::ConfigMsg")]
pub struct ConfigMsg {
    /// Identifies the run: random, drawn by the plant at its start (a restarted node joins
    /// the same run; a message with another id is of another run).
    pub run_id: u64,
    /// The plant's process id.
    pub plant_pid: u32,
    /// Zero.
    pub _reserved0: u32,
    pub ts: f64,
    /// 0 = SMPC, 1 = MBD.
    pub method: u32,
    /// 0 = cs2, 1 = cs2-table-literal.
    pub param_set: u32,
    pub n_waypoints: u32,
    pub n_speed: u32,
    pub waypoints: [[f64; 2]; MAX_WAYPOINTS],
    pub speed: [[f64; 2]; MAX_SPEED_STEPS],
    pub delta: f64,
    pub switch_distance: f64,
    pub beta_time_constant: f64,
    pub adaptive_gain: f64,
    /// 0 measured, 1 filtered, 2 zero, 3 adaptive.
    pub beta_mode: u32,
    /// 0 jacobian, 1 literal.
    pub surge_model: u32,
    /// q, r, tau_max, dtau_max.
    pub heading: [f64; 4],
    pub surge: [f64; 4],
    pub qp_max_iter: u32,
    /// Options ([`wire::Config::flags`]): bit 0 the heading preview of the next leg.
    pub flags: u32,
}

impl ConfigMsg {
    /// Encodes a controller configuration whose vessel parameters are the named set `set`
    /// (through [`wire::Config::encode`]: one encoding for every link).
    pub fn encode(run_id: u64, set: ParamSet, c: &ControllerConfig<f64>) -> Self {
        ConfigMsg::from(&wire::Config::encode(run_id, std::process::id(), set, c))
    }

    /// Decodes into a controller configuration in float type T; the error names the field
    /// (through [`wire::Config::decode`]: every node builds its controller the same way).
    pub fn decode<T: Real>(&self) -> Result<ControllerConfig<T>, &'static str> {
        self.to_wire()?.decode::<T>()
    }

    /// The configuration as a byte link carries it; the error names a bad count.
    pub fn to_wire(&self) -> Result<wire::Config, &'static str> {
        let n_w = self.n_waypoints as usize;
        let n_s = self.n_speed as usize;
        let waypoints = self.waypoints.get(..n_w).ok_or("n_waypoints")?;
        let speed = self.speed.get(..n_s).ok_or("n_speed")?;
        Ok(wire::Config {
            run_id: self.run_id,
            plant_pid: self.plant_pid,
            ts: self.ts,
            method: self.method,
            param_set: self.param_set,
            waypoints: heapless::Vec::from_slice(waypoints).map_err(|_| "n_waypoints")?,
            speed: heapless::Vec::from_slice(speed).map_err(|_| "n_speed")?,
            delta: self.delta,
            switch_distance: self.switch_distance,
            beta_time_constant: self.beta_time_constant,
            adaptive_gain: self.adaptive_gain,
            beta_mode: self.beta_mode,
            surge_model: self.surge_model,
            heading: self.heading,
            surge: self.surge,
            qp_max_iter: self.qp_max_iter,
            flags: self.flags,
            period_ns: 0,
        })
    }
}

impl From<&wire::Config> for ConfigMsg {
    fn from(c: &wire::Config) -> Self {
        let mut waypoints = [[0.0; 2]; MAX_WAYPOINTS];
        for (d, s) in waypoints.iter_mut().zip(c.waypoints.iter()) {
            *d = *s;
        }
        let mut speed = [[0.0; 2]; MAX_SPEED_STEPS];
        for (d, s) in speed.iter_mut().zip(c.speed.iter()) {
            *d = *s;
        }
        ConfigMsg {
            run_id: c.run_id,
            plant_pid: c.plant_pid,
            _reserved0: 0,
            ts: c.ts,
            method: c.method,
            param_set: c.param_set,
            n_waypoints: c.waypoints.len() as u32,
            n_speed: c.speed.len() as u32,
            waypoints,
            speed,
            delta: c.delta,
            switch_distance: c.switch_distance,
            beta_time_constant: c.beta_time_constant,
            adaptive_gain: c.adaptive_gain,
            beta_mode: c.beta_mode,
            surge_model: c.surge_model,
            heading: c.heading,
            surge: c.surge,
            qp_max_iter: c.qp_max_iter,
            flags: c.flags,
        }
    }
}

impl StateMsg {
    /// The state as a byte link carries it (without `sent_ns`).
    pub fn to_wire(&self) -> wire::State {
        wire::State {
            run_id: self.run_id,
            seq: self.seq,
            t: self.t,
            state: self.state,
            status: self.status,
        }
    }
}

impl CommandMsg {
    /// A command received over a byte link; `node_pid` and `sent_ns` are the host end's
    /// (the process behind the link, the receipt time).
    pub fn from_wire(c: &wire::Command, node_pid: u32, sent_ns: u64) -> Self {
        CommandMsg {
            run_id: c.run_id,
            seq: c.seq,
            t: c.t,
            tau_x: c.tau_x,
            tau_z: c.tau_z,
            psi_d: c.psi_d,
            u_d: c.u_d,
            y_e: c.y_e,
            pc: c.pc,
            leg: c.leg,
            waypoints_reached: c.waypoints_reached,
            qp_iter_heading: c.qp_iter_heading,
            qp_iter_surge: c.qp_iter_surge,
            status: c.status,
            precision_bits: c.precision_bits,
            kind: c.kind,
            step_ns: c.step_ns,
            sent_ns,
            node_pid,
            protocol: if c.kind == COMMAND_STEP { 0 } else { c.cost },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::{align_of, offset_of, size_of};

    /// The layouts docs/formats.md gives a monitor in another language: if this test fails,
    /// the protocol changed and the document must change with it.
    #[test]
    fn message_layouts_are_the_documented_ones() {
        assert_eq!((size_of::<StateMsg>(), align_of::<StateMsg>()), (88, 8));
        let state = [
            offset_of!(StateMsg, run_id),
            offset_of!(StateMsg, seq),
            offset_of!(StateMsg, t),
            offset_of!(StateMsg, state),
            offset_of!(StateMsg, sent_ns),
            offset_of!(StateMsg, status),
            offset_of!(StateMsg, _reserved),
        ];
        assert_eq!(state, [0, 8, 16, 24, 72, 80, 84]);
        assert_eq!((size_of::<CommandMsg>(), align_of::<CommandMsg>()), (120, 8));
        let command = [
            offset_of!(CommandMsg, run_id),
            offset_of!(CommandMsg, seq),
            offset_of!(CommandMsg, t),
            offset_of!(CommandMsg, tau_x),
            offset_of!(CommandMsg, tau_z),
            offset_of!(CommandMsg, psi_d),
            offset_of!(CommandMsg, u_d),
            offset_of!(CommandMsg, y_e),
            offset_of!(CommandMsg, pc),
            offset_of!(CommandMsg, leg),
            offset_of!(CommandMsg, waypoints_reached),
            offset_of!(CommandMsg, qp_iter_heading),
            offset_of!(CommandMsg, qp_iter_surge),
            offset_of!(CommandMsg, status),
            offset_of!(CommandMsg, precision_bits),
            offset_of!(CommandMsg, kind),
            offset_of!(CommandMsg, step_ns),
            offset_of!(CommandMsg, sent_ns),
            offset_of!(CommandMsg, node_pid),
            offset_of!(CommandMsg, protocol),
        ];
        assert_eq!(
            command,
            [0, 8, 16, 24, 32, 40, 48, 56, 64, 72, 76, 80, 82, 84, 88, 92, 96, 104, 112, 116]
        );
        assert_eq!((size_of::<ConfigMsg>(), align_of::<ConfigMsg>()), (920, 8));
        let config = [
            offset_of!(ConfigMsg, run_id),
            offset_of!(ConfigMsg, plant_pid),
            offset_of!(ConfigMsg, _reserved0),
            offset_of!(ConfigMsg, ts),
            offset_of!(ConfigMsg, method),
            offset_of!(ConfigMsg, param_set),
            offset_of!(ConfigMsg, n_waypoints),
            offset_of!(ConfigMsg, n_speed),
            offset_of!(ConfigMsg, waypoints),
            offset_of!(ConfigMsg, speed),
            offset_of!(ConfigMsg, delta),
            offset_of!(ConfigMsg, switch_distance),
            offset_of!(ConfigMsg, beta_time_constant),
            offset_of!(ConfigMsg, adaptive_gain),
            offset_of!(ConfigMsg, beta_mode),
            offset_of!(ConfigMsg, surge_model),
            offset_of!(ConfigMsg, heading),
            offset_of!(ConfigMsg, surge),
            offset_of!(ConfigMsg, qp_max_iter),
            offset_of!(ConfigMsg, flags),
        ];
        assert_eq!(
            config,
            [0, 8, 12, 16, 24, 28, 32, 36, 40, 552, 808, 816, 824, 832, 840, 844, 848, 880, 912, 916]
        );
    }
}
