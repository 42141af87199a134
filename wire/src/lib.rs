//! The plant-controller messages on a byte link: a UART to a microcontroller, a serial
//! device, the socket QEMU gives its emulated UART.
//!
//! The content is that of the shared-memory messages of `shm-bridge` (the run id, the
//! sequence numbers, the message kinds, every field the node or the plant uses); a frame is
//!
//! ```text
//! COBS( postcard(Message) ++ CRC-32C(postcard(Message)) little-endian ) ++ 0x00
//! ```
//!
//! [`postcard`] serializes (varint integers, f64 as 8 bytes little-endian, the enum's
//! variant index first), [`crc`] computes the CRC-32/ISCSI (Castagnoli) of those bytes, the
//! COBS encoding ([`cobs`], through postcard's flavour) removes every zero byte, and one zero
//! byte ends the frame. A receiver that joins mid-stream, or sees a frame broken in transit,
//! loses at most that frame: it drops bytes up to the next zero and decodes from there
//! ([`Decoder`]).
//!
//! `no_std`, no allocation: the host (`plant hil --link qemu`) and the firmware share this
//! crate.

#![no_std]
#![deny(unsafe_code)]
#![deny(missing_docs)]

use controller::controller::MAX_SPEED_STEPS;
use controller::guidance::MAX_WAYPOINTS;
use controller::{
    BetaMode, ControllerConfig, ControllerKind, GuidanceConfig, MpcTuning, ParamSet, QpSettings, Real,
    StepOutput, StepStatus, SurgeModelForm, VesselParams,
};
use crc::{Crc, CRC_32_ISCSI};
use postcard::ser_flavors::crc::CrcModifier;
use postcard::ser_flavors::{Cobs, Slice};
use serde::{Deserialize, Serialize};

/// The CRC of every frame: CRC-32/ISCSI (Castagnoli, polynomial 0x1EDC6F41, reflected).
pub const CRC: Crc<u32> = Crc::<u32>::new(&CRC_32_ISCSI);

/// The longest frame, delimiter included (a configuration with every way-point and speed
/// step is about 900 bytes; pinned by a test).
pub const MAX_FRAME: usize = 1024;

/// [`State::status`]: a state to answer.
pub const STATE_RUN: u32 = 0;
/// [`State::status`]: the run is over.
pub const STATE_END: u32 = 1;

/// [`Command::kind`]: the command answering state `seq`.
pub const COMMAND_STEP: u32 = 0;
/// [`Command::kind`]: the node has the run's configuration and listens for its states.
pub const COMMAND_READY: u32 = 1;
/// [`Command::kind`]: the node cannot build a controller from the run's configuration.
pub const COMMAND_REFUSED: u32 = 2;

/// Plant -> node: the measured state at tick `seq` (`StateMsg` without `sent_ns`: the
/// plant's monotonic clock means nothing to a microcontroller).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct State {
    /// The run (see [`Config::run_id`]).
    pub run_id: u64,
    /// The tick, from 0.
    pub seq: u64,
    /// Simulated time, s.
    pub t: f64,
    /// x, y (m, NED), psi (rad), u, v (m/s), r (rad/s).
    pub state: [f64; 6],
    /// [`STATE_RUN`] or [`STATE_END`].
    pub status: u32,
}

/// What [`Command::cost`] counts.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum CostUnit {
    /// Not measured.
    #[default]
    None,
    /// Instructions (QEMU with `-icount shift=0`, counted through SysTick).
    Instructions,
    /// Core clock cycles (silicon, the DWT cycle counter).
    Cycles,
}

impl CostUnit {
    /// The name in summary.json.
    pub const fn name(self) -> &'static str {
        match self {
            CostUnit::None => "none",
            CostUnit::Instructions => "instructions",
            CostUnit::Cycles => "cycles",
        }
    }
}

/// Node -> plant: the command answering state `seq` with the telemetry the plant logs
/// (`CommandMsg` without `sent_ns` and `node_pid`, which the host end of the link fills in,
/// and with the tick's cost measured on the target).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Command {
    /// The run it answers.
    pub run_id: u64,
    /// The state it answers.
    pub seq: u64,
    /// The state's time, s.
    pub t: f64,
    /// Surge force command.
    pub tau_x: f64,
    /// Yaw moment command.
    pub tau_z: f64,
    /// Desired heading, rad.
    pub psi_d: f64,
    /// Commanded surge speed, m/s.
    pub u_d: f64,
    /// Cross-track error, m.
    pub y_e: f64,
    /// Added resistance pc, m/s^2.
    pub pc: f64,
    /// The current leg.
    pub leg: u32,
    /// Way-points reached so far.
    pub waypoints_reached: u32,
    /// Iterations of the heading QP.
    pub qp_iter_heading: u16,
    /// Iterations of the surge QP.
    pub qp_iter_surge: u16,
    /// `step_status_code` of the controller's status.
    pub status: u32,
    /// 32 or 64: the controller's float type.
    pub precision_bits: u32,
    /// [`COMMAND_STEP`], [`COMMAND_READY`] or [`COMMAND_REFUSED`].
    pub kind: u32,
    /// `Controller::step` in ns of the node's clock (under QEMU `-icount shift=0` virtual
    /// ns, one per instruction).
    pub step_ns: u64,
    /// `Controller::step` measured on the target, in `cost_unit`.
    pub cost: u32,
    /// What `cost` counts.
    pub cost_unit: CostUnit,
}

/// What the messages mean, as a number both ends compare at the handshake (a node's READY
/// carries it): a node and a plant built from different sources refuse each other instead of
/// running with different meanings. 1: the first protocol; 2: status 5, `BudgetExit`, and a
/// QP budget that the node applies; 3: method 2, the coupled MPC (a node of protocol 2 would
/// refuse it as a bad field rather than as another build); 4: `Config::flags` (the heading
/// preview). Raise it with any change of what a field means.
pub const PROTOCOL: u32 = 4;

/// [`Config::flags`]: the heading preview of the next leg.
pub const FLAG_PREVIEW: u32 = 1;

/// The `CommandMsg::status` code of a controller status (the same codes as shm-bridge's).
pub const fn step_status_code(s: StepStatus) -> u32 {
    match s {
        StepStatus::Ok => 0,
        StepStatus::QpFallback => 1,
        StepStatus::InvalidMeasurement => 2,
        StepStatus::ReconfigureFailed => 3,
        StepStatus::TimeJump => 4,
        StepStatus::BudgetExit => 5,
    }
}

impl Command {
    /// The message for a controller step (the node fills in `step_ns` and the cost).
    pub fn from_step<T: Real>(run_id: u64, seq: u64, t: f64, out: &StepOutput<T>) -> Self {
        let tm = &out.telemetry;
        Command {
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
            ..Command::default()
        }
    }

    /// The handshake of a node that has run `run_id`'s configuration.
    pub fn ready(run_id: u64, precision_bits: u32) -> Self {
        Command {
            run_id,
            kind: COMMAND_READY,
            precision_bits,
            // A READY carries no cost: the field names the node's protocol instead.
            cost: PROTOCOL,
            ..Command::default()
        }
    }

    /// The answer of a node that cannot serve run `run_id` with its configuration.
    pub fn refused(run_id: u64, precision_bits: u32) -> Self {
        Command {
            kind: COMMAND_REFUSED,
            ..Command::ready(run_id, precision_bits)
        }
    }
}

/// Plant -> node, once per run: the controller configuration of the scenario (`ConfigMsg`,
/// with the way-points and speed steps as long as they are).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Config {
    /// Identifies the run (random, drawn by the plant).
    pub run_id: u64,
    /// The plant's process id.
    pub plant_pid: u32,
    /// Sample time, s.
    pub ts: f64,
    /// 0 = SMPC, 1 = MBD.
    pub method: u32,
    /// 0 = cs2, 1 = cs2-table-literal.
    pub param_set: u32,
    /// Way-points [x, y], m.
    pub waypoints: heapless::Vec<[f64; 2], MAX_WAYPOINTS>,
    /// Speed steps [t, u_d].
    pub speed: heapless::Vec<[f64; 2], MAX_SPEED_STEPS>,
    /// LOS lookahead, m.
    pub delta: f64,
    /// Way-point switching distance, m.
    pub switch_distance: f64,
    /// Filter time constant of beta, s.
    pub beta_time_constant: f64,
    /// Gain of the adaptive beta.
    pub adaptive_gain: f64,
    /// 0 measured, 1 filtered, 2 zero, 3 adaptive.
    pub beta_mode: u32,
    /// 0 jacobian, 1 literal.
    pub surge_model: u32,
    /// Heading tuning: q, r, tau_max, dtau_max.
    pub heading: [f64; 4],
    /// Surge tuning: q, r, tau_max, dtau_max.
    pub surge: [f64; 4],
    /// The QP's iteration limit.
    pub qp_max_iter: u32,
    /// Options, one bit each: bit 0 the heading preview of the next leg
    /// ([`GuidanceConfig::preview`]); the others zero.
    pub flags: u32,
    /// 0: lockstep, the node answers each state when it comes. Otherwise the node keeps
    /// this period itself (its timer): half a period after the first state, and every
    /// period from then on, it steps the controller on the newest state received and sends
    /// the command (a byte link's field; `ConfigMsg` has none).
    pub period_ns: u64,
}

fn tuning_array<T: Real>(t: &MpcTuning<T>) -> [f64; 4] {
    [
        t.q.as_f64(),
        t.r.as_f64(),
        t.tau_max.as_f64(),
        t.dtau_max.as_f64(),
    ]
}

fn tuning_of<T: Real>(a: &[f64; 4]) -> MpcTuning<T> {
    MpcTuning {
        q: T::of(a[0]),
        r: T::of(a[1]),
        tau_max: T::of(a[2]),
        dtau_max: T::of(a[3]),
    }
}

impl Config {
    /// Encodes a controller configuration whose vessel parameters are the named set `set`.
    pub fn encode(run_id: u64, plant_pid: u32, set: ParamSet, c: &ControllerConfig<f64>) -> Self {
        Config {
            run_id,
            plant_pid,
            ts: c.ts,
            method: match c.method {
                ControllerKind::Smpc => 0,
                ControllerKind::Mbd => 1,
                ControllerKind::Coupled => 2,
            },
            param_set: match set {
                ParamSet::Cs2 => 0,
                ParamSet::Cs2TableLiteral => 1,
            },
            waypoints: c.waypoints.clone(),
            speed: c.speed.clone(),
            delta: c.guidance.delta,
            switch_distance: c.guidance.switch_distance,
            beta_time_constant: c.guidance.beta_time_constant,
            adaptive_gain: c.guidance.adaptive_gain,
            beta_mode: match c.guidance.beta_mode {
                BetaMode::Measured => 0,
                BetaMode::Filtered => 1,
                BetaMode::Zero => 2,
                BetaMode::Adaptive => 3,
            },
            surge_model: match c.surge_model {
                SurgeModelForm::Jacobian => 0,
                SurgeModelForm::Literal => 1,
            },
            heading: tuning_array(&c.heading),
            surge: tuning_array(&c.surge),
            qp_max_iter: c.qp.max_iter as u32,
            flags: u32::from(c.guidance.preview) * FLAG_PREVIEW,
            period_ns: 0,
        }
    }

    /// Decodes into a controller configuration in float type T; the error names the field.
    /// Every node (the host's `controller-node`, the firmware) builds its controller from
    /// this.
    pub fn decode<T: Real>(&self) -> Result<ControllerConfig<T>, &'static str> {
        let set = match self.param_set {
            0 => ParamSet::Cs2,
            1 => ParamSet::Cs2TableLiteral,
            _ => return Err("param_set"),
        };
        let mut waypoints = heapless::Vec::new();
        for w in self.waypoints.iter() {
            waypoints
                .push([T::of(w[0]), T::of(w[1])])
                .map_err(|_| "n_waypoints")?;
        }
        let mut speed = heapless::Vec::new();
        for s in self.speed.iter() {
            speed.push([T::of(s[0]), T::of(s[1])]).map_err(|_| "n_speed")?;
        }
        let qp = QpSettings {
            max_iter: u16::try_from(self.qp_max_iter).map_err(|_| "qp_max_iter")?,
            ..QpSettings::mpc()
        };
        Ok(ControllerConfig {
            params: VesselParams::<f64>::named(set).cast(),
            ts: T::of(self.ts),
            method: match self.method {
                0 => ControllerKind::Smpc,
                1 => ControllerKind::Mbd,
                2 => ControllerKind::Coupled,
                _ => return Err("method"),
            },
            waypoints,
            speed,
            guidance: GuidanceConfig {
                delta: T::of(self.delta),
                switch_distance: T::of(self.switch_distance),
                beta_mode: match self.beta_mode {
                    0 => BetaMode::Measured,
                    1 => BetaMode::Filtered,
                    2 => BetaMode::Zero,
                    3 => BetaMode::Adaptive,
                    _ => return Err("beta_mode"),
                },
                beta_time_constant: T::of(self.beta_time_constant),
                adaptive_gain: T::of(self.adaptive_gain),
                preview: match self.flags {
                    0 => false,
                    FLAG_PREVIEW => true,
                    _ => return Err("flags"),
                },
            },
            heading: tuning_of(&self.heading),
            surge: tuning_of(&self.surge),
            surge_model: match self.surge_model {
                0 => SurgeModelForm::Jacobian,
                1 => SurgeModelForm::Literal,
                _ => return Err("surge_model"),
            },
            qp,
        })
    }
}

/// One frame's content.
// The configuration (~900 bytes) is the large variant: no allocator to box it, and a
// message lives only while a frame is encoded or decoded.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Message {
    /// Plant -> node: the run's configuration.
    Config(Config),
    /// Plant -> node: a state (or the end of the run).
    State(State),
    /// Node -> plant: a command, the handshake or a refusal.
    Command(Command),
    /// Either way: the last frame received was broken (CRC, framing); send it again.
    Nak,
}

/// Why a message could not be framed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BufferTooSmall;

/// Frames `m` into `buf`: the bytes to send, the closing zero included.
pub fn encode<'a>(m: &Message, buf: &'a mut [u8]) -> Result<&'a [u8], BufferTooSmall> {
    let cobs = Cobs::try_new(Slice::new(buf)).map_err(|_| BufferTooSmall)?;
    let out = postcard::serialize_with_flavor(m, CrcModifier::new(cobs, CRC.digest()))
        .map_err(|_| BufferTooSmall)?;
    Ok(out)
}

/// Why a frame was dropped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameError {
    /// Longer than [`MAX_FRAME`] before its closing zero (garbage, or a lost delimiter).
    TooLong,
    /// Not a valid COBS encoding.
    Framing,
    /// The CRC does not match: a bit changed in transit.
    Crc,
    /// The CRC matches but the content is no message (another protocol's frame).
    Malformed,
}

/// Reassembles frames from a byte stream, `N` bytes of buffer (at least [`MAX_FRAME`] for
/// every message). Never allocates; after a broken frame it resynchronizes at the next zero
/// byte.
pub struct Decoder<const N: usize = MAX_FRAME> {
    buf: [u8; N],
    len: usize,
    overflow: bool,
}

impl<const N: usize> Default for Decoder<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> Decoder<N> {
    /// An empty decoder.
    pub const fn new() -> Self {
        Decoder {
            buf: [0; N],
            len: 0,
            overflow: false,
        }
    }

    /// Whether a frame is partly received.
    pub fn in_frame(&self) -> bool {
        self.len > 0 || self.overflow
    }

    /// Takes one byte; at a frame's end, the message or why the frame was dropped. Zero
    /// bytes between frames are ignored.
    pub fn feed(&mut self, byte: u8) -> Option<Result<Message, FrameError>> {
        if byte != 0 {
            if self.len < N {
                self.buf[self.len] = byte;
                self.len += 1;
            } else {
                self.overflow = true;
            }
            return None;
        }
        let len = core::mem::replace(&mut self.len, 0);
        if core::mem::replace(&mut self.overflow, false) {
            return Some(Err(FrameError::TooLong));
        }
        if len == 0 {
            return None;
        }
        Some(decode_frame(&mut self.buf[..len]))
    }
}

/// Decodes one frame's bytes (without the closing zero), in place.
pub fn decode_frame(frame: &mut [u8]) -> Result<Message, FrameError> {
    let n = cobs::decode_in_place(frame).map_err(|_| FrameError::Framing)?;
    if n < 5 {
        return Err(FrameError::Malformed);
    }
    postcard::from_bytes_crc32(&frame[..n], CRC.digest()).map_err(|e| match e {
        postcard::Error::DeserializeBadCrc => FrameError::Crc,
        _ => FrameError::Malformed,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state() -> Message {
        Message::State(State {
            run_id: 0xdead_beef_0123_4567,
            seq: 3999,
            t: 399.9,
            state: [1.5, -2.25, 0.1, 0.3, -0.01, 0.002],
            status: STATE_RUN,
        })
    }

    fn command() -> Message {
        Message::Command(Command {
            run_id: u64::MAX,
            seq: 3999,
            t: 399.9,
            tau_x: 2.5,
            tau_z: -0.4999999,
            psi_d: 1.0,
            u_d: 0.3,
            y_e: -0.02,
            pc: 1e-3,
            leg: 3,
            waypoints_reached: 4,
            qp_iter_heading: 12,
            qp_iter_surge: 3,
            status: 0,
            precision_bits: 32,
            kind: COMMAND_STEP,
            step_ns: 208_760,
            cost: 208_760,
            cost_unit: CostUnit::Instructions,
        })
    }

    fn config() -> Message {
        let mut waypoints = heapless::Vec::new();
        for i in 0..MAX_WAYPOINTS {
            waypoints.push([i as f64 * 1.1e3, -(i as f64) / 3.0]).unwrap();
        }
        let mut speed = heapless::Vec::new();
        for i in 0..MAX_SPEED_STEPS {
            speed.push([i as f64 * 10.0, 0.1 + i as f64 / 7.0]).unwrap();
        }
        Message::Config(Config {
            run_id: u64::MAX,
            plant_pid: u32::MAX,
            ts: 0.1,
            method: 1,
            param_set: 0,
            waypoints,
            speed,
            delta: 1.0,
            switch_distance: 0.5,
            beta_time_constant: 5.0,
            adaptive_gain: 0.1,
            beta_mode: 1,
            surge_model: 0,
            heading: [1.0, 2.0, 1.0, 0.5],
            surge: [3.0, 4.0, 5.0, 0.5],
            qp_max_iter: u32::MAX,
            flags: u32::MAX,
            period_ns: u64::MAX,
        })
    }

    fn frame(m: &Message) -> heapless::Vec<u8, MAX_FRAME> {
        let mut buf = [0u8; MAX_FRAME];
        let f = encode(m, &mut buf).unwrap();
        heapless::Vec::from_slice(f).unwrap()
    }

    fn decode_all(bytes: &[u8]) -> heapless::Vec<Result<Message, FrameError>, 16> {
        let mut d = Decoder::<MAX_FRAME>::new();
        let mut out = heapless::Vec::new();
        for &b in bytes {
            if let Some(r) = d.feed(b) {
                out.push(r).unwrap();
            }
        }
        out
    }

    #[test]
    fn every_message_round_trips_and_a_frame_is_zero_free_but_for_its_end() {
        for m in [state(), command(), config(), Message::Nak] {
            let f = frame(&m);
            assert_eq!(f.last(), Some(&0));
            assert!(!f[..f.len() - 1].contains(&0));
            let got = decode_all(&f);
            assert_eq!(got.len(), 1);
            assert_eq!(got[0], Ok(m));
        }
    }

    #[test]
    fn the_largest_frame_fits_max_frame() {
        let f = frame(&config());
        assert!(f.len() <= MAX_FRAME, "{}", f.len());
        let mut small = [0u8; 64];
        assert_eq!(encode(&config(), &mut small), Err(BufferTooSmall));
    }

    #[test]
    fn frame_sizes_are_the_documented_ones() {
        // README and docs/formats.md quote these: the worst run id (a 10-byte varint),
        // seq 3999 (two bytes), a cost of 208,760 (three bytes).
        assert_eq!(frame(&state()).len(), 76);
        assert_eq!(frame(&command()).len(), 89);
        assert!(frame(&config()).len() < 1000);
    }

    #[test]
    fn papers_configuration_is_one_short_frame_and_decodes_as_it_was() {
        let c = controller::selftest::paper_config::<f64>(ControllerKind::Mbd);
        let cfg = Config::encode(u64::MAX, u32::MAX, ParamSet::Cs2, &c);
        assert_eq!(frame(&Message::Config(cfg.clone())).len(), 248);
        let back: ControllerConfig<f64> = cfg.decode().unwrap();
        assert_eq!(back.waypoints, c.waypoints);
        assert_eq!(back.speed, c.speed);
    }

    #[test]
    fn the_heading_preview_crosses_the_link_and_an_unknown_flag_is_refused() {
        for preview in [false, true] {
            let mut c = controller::selftest::paper_config::<f64>(ControllerKind::Mbd);
            c.guidance.preview = preview;
            let cfg = Config::encode(1, 2, ParamSet::Cs2, &c);
            assert_eq!(cfg.flags, u32::from(preview));
            let back: ControllerConfig<f32> = cfg.decode().unwrap();
            assert_eq!(back.guidance.preview, preview);
        }
        let c = controller::selftest::paper_config::<f64>(ControllerKind::Mbd);
        for flags in [2, 3, 1 << 31] {
            let cfg = Config {
                flags,
                ..Config::encode(1, 2, ParamSet::Cs2, &c)
            };
            assert_eq!(cfg.decode::<f64>().err(), Some("flags"), "{flags:#x}");
        }
    }

    #[test]
    fn every_controller_kind_round_trips_through_the_config_frame_and_an_unknown_one_is_refused() {
        for kind in ControllerKind::ALL {
            let c = controller::selftest::paper_config::<f64>(kind);
            let cfg = Config::encode(7, 1, ParamSet::Cs2, &c);
            let Message::Config(got) = decode_all(&frame(&Message::Config(cfg.clone())))[0]
                .clone()
                .unwrap()
            else {
                panic!("not a config");
            };
            assert_eq!(got, cfg);
            let back: ControllerConfig<f64> = got.decode().unwrap();
            assert_eq!(back.method, kind);
        }
        let mut bad = Config::encode(
            7,
            1,
            ParamSet::Cs2,
            &controller::selftest::paper_config::<f64>(ControllerKind::Coupled),
        );
        bad.method = 3;
        assert_eq!(bad.decode::<f64>().map(|c| c.method), Err("method"));
    }

    #[test]
    fn a_flipped_bit_anywhere_is_rejected() {
        let good = frame(&command());
        for i in 0..good.len() - 1 {
            for bit in 0..8 {
                let mut f = good.clone();
                f[i] ^= 1 << bit;
                for r in decode_all(&f) {
                    assert!(r.is_err(), "byte {i} bit {bit}: {r:?}");
                }
            }
        }
    }

    #[test]
    fn truncated_and_garbage_frames_are_rejected() {
        let good = frame(&state());
        for cut in 1..good.len() - 1 {
            let mut f: heapless::Vec<u8, MAX_FRAME> = heapless::Vec::from_slice(&good[..cut]).unwrap();
            f.push(0).unwrap();
            let got = decode_all(&f);
            assert_eq!(got.len(), 1);
            assert!(got[0].is_err(), "cut at {cut}");
        }
        let garbage = [0x41u8, 0x54, 0x0d, 0x0a, 0x13, 0x37, 0];
        assert!(decode_all(&garbage)[0].is_err());
        // A frame of 0xff without its zero: too long.
        let mut d = Decoder::<64>::new();
        for _ in 0..100 {
            assert_eq!(d.feed(0xff), None);
        }
        assert_eq!(d.feed(0), Some(Err(FrameError::TooLong)));
    }

    #[test]
    fn the_decoder_resynchronizes_after_garbage() {
        let mut stream: heapless::Vec<u8, 4096> = heapless::Vec::new();
        // Joined mid-frame: the tail of a frame, then good frames, garbage between them.
        stream.extend_from_slice(&frame(&config())[500..]).unwrap();
        stream.extend_from_slice(&frame(&state())).unwrap();
        stream.extend_from_slice(&[0, 0, 7, 7, 7]).unwrap();
        stream.extend_from_slice(&[0]).unwrap();
        stream.extend_from_slice(&frame(&command())).unwrap();
        let got = decode_all(&stream);
        assert_eq!(got.len(), 4, "{got:?}");
        assert!(got[0].is_err());
        assert_eq!(got[1], Ok(state()));
        assert!(got[2].is_err());
        assert_eq!(got[3], Ok(command()));
    }
}
