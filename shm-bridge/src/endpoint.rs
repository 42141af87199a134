//! The two endpoints over iceoryx2: the plant side and the controller side.
//!
//! Per run `NAME`, five services: `mbd-ship/NAME/config` (publish-subscribe, history 1),
//! `mbd-ship/NAME/state` and `mbd-ship/NAME/command` (publish-subscribe), and the events
//! `mbd-ship/NAME/state-ready` and `mbd-ship/NAME/command-ready` that wake the other side.

use crate::messages::{CommandMsg, ConfigMsg, StateMsg};
use core::time::Duration;
use iceoryx2::node::NodeView;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use std::fmt;
use std::time::Instant;

type Ipc = ipc::Service;

/// A failure of the bridge, with the operation that failed.
#[derive(Debug, Clone)]
pub struct BridgeError(pub String);

impl fmt::Display for BridgeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for BridgeError {}

fn err<E: fmt::Debug>(what: &str) -> impl FnOnce(E) -> BridgeError + '_ {
    move |e| BridgeError(format!("{what}: {e:?}"))
}

/// How a side waits for the other.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WaitMode {
    /// Block on the iceoryx2 event (a listener), re-checking the data after every wake-up.
    Event,
    /// Spin on the subscriber: the lowest latency, one core busy.
    Poll,
}

/// The node name of the controller side of run `service`.
pub fn controller_node_name(service: &str) -> String {
    format!("controller-node/{service}")
}

fn service_name(service: &str, part: &str) -> Result<ServiceName, BridgeError> {
    let s = format!("mbd-ship/{service}/{part}");
    ServiceName::new(&s).map_err(err("service name"))
}

fn create_node(name: &str) -> Result<Node<Ipc>, BridgeError> {
    let node_name = NodeName::new(name).map_err(err("node name"))?;
    NodeBuilder::new()
        .name(&node_name)
        // The tools handle their own signals (and a killed peer must not stop this side).
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(err("create iceoryx2 node"))
}

fn pubsub<T: ZeroCopySend + std::fmt::Debug + Copy + 'static>(
    node: &Node<Ipc>,
    service: &str,
    part: &str,
    history: usize,
) -> Result<PubSubFactory<Ipc, T, ()>, BridgeError> {
    node.service_builder(&service_name(service, part)?)
        .publish_subscribe::<T>()
        .enable_safe_overflow(true)
        .history_size(history)
        .subscriber_max_buffer_size(history.max(4))
        .max_publishers(4)
        .max_subscribers(4)
        .max_nodes(8)
        .open_or_create()
        .map_err(err(part))
}

fn event(
    node: &Node<Ipc>,
    service: &str,
    part: &str,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<Ipc>, BridgeError> {
    node.service_builder(&service_name(service, part)?)
        .event()
        .max_notifiers(4)
        .max_listeners(4)
        .max_nodes(8)
        .open_or_create()
        .map_err(err(part))
}

/// iceoryx2 logs at warning level by default (a missing config file, for one); the tools
/// report their own errors, so only iceoryx2's errors are shown.
fn quiet_iceoryx2() {
    set_log_level(LogLevel::Error);
}

/// Removes what killed processes of earlier runs left in shared memory. Returns the number
/// of dead nodes cleaned up.
pub fn cleanup_stale_nodes() -> u64 {
    let mut cleaned = 0;
    let _ = Node::<Ipc>::list(Config::global_config(), |state| {
        if let NodeState::Dead(view) = state {
            if view.try_remove_stale_resources().is_ok() {
                cleaned += 1;
            }
        }
        CallbackProgression::Continue
    });
    cleaned
}

/// Whether a node named `name` is registered: Some(true) alive, Some(false) dead, None absent.
pub fn node_alive(name: &str) -> Option<bool> {
    let mut found = None;
    let _ = Node::<Ipc>::list(Config::global_config(), |state| {
        let (alive, details) = match &state {
            NodeState::Alive(v) => (true, v.details().clone()),
            NodeState::Dead(v) => (false, v.details().clone()),
            _ => return CallbackProgression::Continue,
        };
        if details.is_some_and(|d| d.name().as_str() == name) {
            found = Some(alive || found == Some(true));
        }
        CallbackProgression::Continue
    });
    found
}

/// Waits for new data: returns once `ready()` is true or the deadline passed. A wake-up
/// without data (spurious, or a notification for older data) is not a timeout: re-check
/// and keep waiting until the caller's own deadline.
fn wait_until(
    listener: &Listener<Ipc>,
    mode: WaitMode,
    deadline: Instant,
    mut ready: impl FnMut() -> Result<bool, BridgeError>,
) -> Result<bool, BridgeError> {
    loop {
        if ready()? {
            return Ok(true);
        }
        let now = Instant::now();
        if now >= deadline {
            return Ok(false);
        }
        match mode {
            WaitMode::Poll => std::hint::spin_loop(),
            WaitMode::Event => {
                listener
                    .timed_wait(|_| {}, deadline - now)
                    .map_err(err("wait on event"))?;
            }
        }
    }
}

/// What one wait for a command saw.
#[derive(Clone, Copy, Debug, Default)]
pub struct CommandWait {
    /// The answer to the state waited for.
    pub reply: Option<CommandMsg>,
    /// Answers to earlier states (late, or out of order).
    pub stale: usize,
    /// Further copies of the answer.
    pub duplicates: usize,
    /// Answers carrying a sequence number not sent yet.
    pub future: usize,
}

/// The plant's side.
pub struct PlantEndpoint {
    node: Node<Ipc>,
    pub service: String,
    config_pub: Publisher<Ipc, ConfigMsg, ()>,
    state_pub: Publisher<Ipc, StateMsg, ()>,
    command_service: PubSubFactory<Ipc, CommandMsg, ()>,
    command_sub: Subscriber<Ipc, CommandMsg, ()>,
    state_ready: Notifier<Ipc>,
    command_ready: Listener<Ipc>,
    state_service: PubSubFactory<Ipc, StateMsg, ()>,
}

impl PlantEndpoint {
    /// Opens (or creates) the services of run `service`.
    pub fn new(service: &str) -> Result<Self, BridgeError> {
        quiet_iceoryx2();
        cleanup_stale_nodes();
        let node = create_node(&format!("plant/{service}"))?;
        let config = pubsub::<ConfigMsg>(&node, service, "config", 1)?;
        let state_service = pubsub::<StateMsg>(&node, service, "state", 0)?;
        let command_service = pubsub::<CommandMsg>(&node, service, "command", 0)?;
        let state_ready = event(&node, service, "state-ready")?;
        let command_ready = event(&node, service, "command-ready")?;
        Ok(PlantEndpoint {
            config_pub: config
                .publisher_builder()
                .create()
                .map_err(err("config publisher"))?,
            state_pub: state_service
                .publisher_builder()
                .create()
                .map_err(err("state publisher"))?,
            command_sub: command_service
                .subscriber_builder()
                .create()
                .map_err(err("command subscriber"))?,
            state_ready: state_ready
                .notifier_builder()
                .create()
                .map_err(err("state notifier"))?,
            command_ready: command_ready
                .listener_builder()
                .create()
                .map_err(err("command listener"))?,
            state_service,
            command_service,
            node,
            service: service.to_string(),
        })
    }

    /// Publishes the run's configuration (kept as history for nodes that join later).
    pub fn publish_config(&self, c: &ConfigMsg) -> Result<(), BridgeError> {
        self.config_pub.send_copy(*c).map_err(err("send config"))?;
        Ok(())
    }

    /// Hands the kept configuration to subscribers that joined since (iceoryx2 delivers
    /// history when the publisher updates its connections).
    pub fn offer_config(&self) -> Result<(), BridgeError> {
        self.config_pub
            .update_connections()
            .map_err(err("update config connections"))
    }

    /// True once a controller node subscribes to the states and publishes commands.
    pub fn controller_connected(&self) -> bool {
        self.state_service.dynamic_config().number_of_subscribers() > 0
            && self.command_service.dynamic_config().number_of_publishers() > 0
    }

    /// Publishes state k and wakes the controller.
    pub fn publish_state(&self, s: &StateMsg) -> Result<(), BridgeError> {
        self.state_pub.send_copy(*s).map_err(err("send state"))?;
        self.state_ready.notify().map_err(err("notify state"))?;
        Ok(())
    }

    /// Waits for the command answering state `seq` until `deadline`. Commands for other
    /// states (late answers, or out of order) are dropped but counted: they prove the
    /// controller is alive, only slow. A second copy of the answer is a duplicate, counted
    /// and dropped. `reply: None` is a deadline miss.
    pub fn wait_command(
        &self,
        seq: u64,
        deadline: Instant,
        mode: WaitMode,
    ) -> Result<CommandWait, BridgeError> {
        let mut w = CommandWait::default();
        let sub = &self.command_sub;
        wait_until(&self.command_ready, mode, deadline, || {
            while let Some(sample) = sub.receive().map_err(err("receive command"))? {
                let c = *sample;
                if c.seq == seq {
                    if w.reply.is_some() {
                        w.duplicates += 1;
                    } else {
                        w.reply = Some(c);
                    }
                } else if c.seq < seq {
                    w.stale += 1;
                } else {
                    // An answer to a state not sent yet: impossible from a correct node.
                    w.future += 1;
                }
            }
            Ok(w.reply.is_some())
        })?;
        Ok(w)
    }

    /// Cleans up dead nodes (a killed controller); returns how many were cleaned.
    pub fn cleanup_dead_nodes(&self) -> u64 {
        self.node.try_cleanup_dead_nodes().cleanups
    }

    /// Whether the controller node of this run is alive (None: none registered).
    pub fn controller_alive(&self) -> Option<bool> {
        node_alive(&controller_node_name(&self.service))
    }
}

/// The controller node's side.
pub struct ControllerEndpoint {
    node: Node<Ipc>,
    state_service: PubSubFactory<Ipc, StateMsg, ()>,
    state_sub: Subscriber<Ipc, StateMsg, ()>,
    command_pub: Publisher<Ipc, CommandMsg, ()>,
    state_ready: Listener<Ipc>,
    command_ready: Notifier<Ipc>,
}

impl ControllerEndpoint {
    /// Joins run `service`: waits up to `timeout` for the plant's configuration, then opens
    /// the state and command ports (so a plant that sees them connected knows the node has
    /// its configuration). Returns `None` in place of the endpoint if no configuration came.
    pub fn connect(service: &str, timeout: Duration) -> Result<Option<(Self, ConfigMsg)>, BridgeError> {
        quiet_iceoryx2();
        let node = create_node(&controller_node_name(service))?;
        let config = pubsub::<ConfigMsg>(&node, service, "config", 1)?;
        let config_sub = config
            .subscriber_builder()
            .create()
            .map_err(err("config subscriber"))?;
        let deadline = Instant::now() + timeout;
        let mut got = None;
        while got.is_none() {
            while let Some(s) = config_sub.receive().map_err(err("receive config"))? {
                got = Some(*s);
            }
            if got.is_none() {
                if Instant::now() >= deadline {
                    return Ok(None);
                }
                std::thread::sleep(Duration::from_micros(500));
            }
        }
        let Some(cfg) = got else { return Ok(None) };
        let state_service = pubsub::<StateMsg>(&node, service, "state", 0)?;
        let command_service = pubsub::<CommandMsg>(&node, service, "command", 0)?;
        let state_ready = event(&node, service, "state-ready")?;
        let command_ready = event(&node, service, "command-ready")?;
        let ep = ControllerEndpoint {
            state_sub: state_service
                .subscriber_builder()
                .create()
                .map_err(err("state subscriber"))?,
            command_pub: command_service
                .publisher_builder()
                .create()
                .map_err(err("command publisher"))?,
            state_ready: state_ready
                .listener_builder()
                .create()
                .map_err(err("state listener"))?,
            command_ready: command_ready
                .notifier_builder()
                .create()
                .map_err(err("command notifier"))?,
            state_service,
            node,
        };
        Ok(Some((ep, cfg)))
    }

    /// The newest state, waiting up to `timeout` (older queued states are skipped: a node
    /// that fell behind answers the present).
    pub fn wait_state(&self, timeout: Duration, mode: WaitMode) -> Result<Option<StateMsg>, BridgeError> {
        let mut got = None;
        let sub = &self.state_sub;
        wait_until(&self.state_ready, mode, Instant::now() + timeout, || {
            while let Some(s) = sub.receive().map_err(err("receive state"))? {
                got = Some(*s);
            }
            Ok(got.is_some())
        })?;
        Ok(got)
    }

    /// Publishes a command and wakes the plant.
    pub fn publish_command(&self, c: &CommandMsg) -> Result<(), BridgeError> {
        self.command_pub.send_copy(*c).map_err(err("send command"))?;
        self.command_ready.notify().map_err(err("notify command"))?;
        Ok(())
    }

    /// True when no plant publishes states any more (after cleaning up dead nodes).
    pub fn plant_gone(&self) -> bool {
        self.node.try_cleanup_dead_nodes();
        self.state_service.dynamic_config().number_of_publishers() == 0
    }
}
