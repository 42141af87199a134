//! The iceoryx2 shared-memory link: the plant's end ([`IceoryxPlant`]) and the node's end
//! ([`IceoryxNode`]).
//!
//! Per run `NAME`, five services: `mbd-ship/NAME/config` (publish-subscribe, history 1),
//! `mbd-ship/NAME/state` and `mbd-ship/NAME/command` (publish-subscribe), and the events
//! `mbd-ship/NAME/state-ready` and `mbd-ship/NAME/command-ready` that wake the other side.
//!
//! Ownership: each service has room for one publisher (one notifier), so one plant and one
//! commanding node own a run; a second plant is refused at once, a second node after
//! 1 s of trying again (the holder may be leaving), and the message names the pid that owns
//! the service (iceoryx2 knows the node behind every port). Up to
//! [`MAX_OBSERVERS`] subscribers and listeners leave room for passive observers (a monitor,
//! a logger) beside the two owners. A killed owner's slot is freed by iceoryx2's dead-node
//! cleanup, which every endpoint runs when it starts.

use crate::link::{LinkError, NodeLink, Peer, PlantLink, WaitMode};
use crate::messages::{CommandMsg, ConfigMsg, StateMsg, COMMAND_READY};
use core::time::Duration;
use iceoryx2::identifiers::UniqueNodeId;
use iceoryx2::node::NodeView;
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::{Notifier, NotifierCreateError};
use iceoryx2::port::publisher::{Publisher, PublisherCreateError};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::event::PortFactory as EventFactory;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use std::time::Instant;

type Ipc = ipc::Service;

/// Passive observers (monitors, loggers) a run has room for on each of its services.
pub const MAX_OBSERVERS: usize = 8;
/// Subscribers (and listeners) a service has room for: the owner on the other side, a
/// replacement node while the old one is cleaned up, and the observers.
const MAX_SUBSCRIBERS: usize = MAX_OBSERVERS + 2;
/// Nodes a service has room for: the two owners, a replacement, a refused second instance,
/// the observers.
const MAX_NODES: usize = MAX_OBSERVERS + 4;
/// The longest single blocking wait: a stop request is seen within this even if no signal
/// interrupts the wait.
const WAIT_SLICE: Duration = Duration::from_millis(50);
/// A blocking wait ends this long before its deadline, and the rest is polled: iceoryx2's
/// timed wait (a socket receive timeout) can return milliseconds after the time asked for,
/// which on a 1 kHz paced tick made every tick a node did not answer start a period late.
const WAIT_GUARD: Duration = Duration::from_millis(5);
/// A node refused because another node holds the run's command side retries for this
/// long: the holder may be on its way out (an orphan of a killed plant leaves when a new
/// run's configuration appears), and a node started at once must not be refused for it.
const TAKEOVER_GRACE: Duration = Duration::from_secs(1);

fn failed<E: std::fmt::Debug>(what: &str) -> impl FnOnce(E) -> LinkError + '_ {
    move |e| LinkError::Failed(format!("iceoryx2: {what}: {e:?}"))
}

/// The longest run name: `controller-node/NAME` must fit iceoryx2's 128-byte node names.
pub const MAX_SERVICE_LEN: usize = 128 - "controller-node/".len();

/// The parts of a run's services.
const PARTS: [&str; 5] = ["config", "state", "command", "state-ready", "command-ready"];

fn plant_node_name(service: &str) -> String {
    format!("plant/{service}")
}

/// The node name of the controller side of run `service`.
pub fn controller_node_name(service: &str) -> String {
    format!("controller-node/{service}")
}

fn service_name(service: &str, part: &str) -> Result<ServiceName, LinkError> {
    ServiceName::new(&format!("mbd-ship/{service}/{part}"))
        .map_err(|e| LinkError::Invalid(format!("--service \"{}\": {e:?}", service.escape_default())))
}

/// Checks a run's service name against what iceoryx2 accepts for every service and node
/// name formed from it (ASCII, and at most 112 bytes: `controller-node/NAME` must fit the
/// 128 bytes of a node name), without touching shared memory.
pub fn validate_service(service: &str) -> Result<(), LinkError> {
    let bad = |why: &str| LinkError::Invalid(format!("--service \"{}\": {why}", service.escape_default()));
    if service.is_empty() {
        return Err(bad("empty"));
    }
    if !service.bytes().all(|b| b.is_ascii_graphic()) {
        return Err(bad("only printable ASCII without spaces is accepted"));
    }
    if service.len() > MAX_SERVICE_LEN {
        return Err(bad(&format!(
            "too long ({} bytes, at most {MAX_SERVICE_LEN})",
            service.len()
        )));
    }
    for part in PARTS {
        service_name(service, part)?;
    }
    for n in [plant_node_name(service), controller_node_name(service)] {
        NodeName::new(&n).map_err(|e| bad(&format!("node name {n}: {e:?}")))?;
    }
    Ok(())
}

fn create_node(name: &str) -> Result<Node<Ipc>, LinkError> {
    let node_name =
        NodeName::new(name).map_err(|e| LinkError::Invalid(format!("node name {name}: {e:?}")))?;
    NodeBuilder::new()
        .name(&node_name)
        // The tools handle their own signals (and a killed peer must not stop this side).
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(failed("create node"))
}

/// A service as opened: the error of a service that exists with other settings, or whose
/// creator gave it room for more than one `what` (opening takes the limits of whoever
/// created the service, at least ours: one publisher must mean one).
fn owned<F, E: std::fmt::Debug>(
    opened: Result<F, E>,
    room: impl Fn(&F) -> usize,
    service: &str,
    part: &str,
    what: &str,
) -> Result<F, LinkError> {
    let f = opened.map_err(|e| {
        LinkError::Invalid(format!(
            "service mbd-ship/{service}/{part} exists with other settings ({e:?}): another program (or version) made it"
        ))
    })?;
    match room(&f) {
        1 => Ok(f),
        n => Err(LinkError::Invalid(format!(
            "service mbd-ship/{service}/{part} was made by another program with room for {n} {what}"
        ))),
    }
}

fn pubsub<T: ZeroCopySend + std::fmt::Debug + Copy + 'static>(
    node: &Node<Ipc>,
    service: &str,
    part: &str,
    history: usize,
) -> Result<PubSubFactory<Ipc, T, ()>, LinkError> {
    let opened = node
        .service_builder(&service_name(service, part)?)
        .publish_subscribe::<T>()
        .enable_safe_overflow(true)
        .history_size(history)
        .subscriber_max_buffer_size(history.max(4))
        .max_publishers(1)
        .max_subscribers(MAX_SUBSCRIBERS)
        .max_nodes(MAX_NODES)
        .open_or_create();
    owned(
        opened,
        |f| f.static_config().max_publishers(),
        service,
        part,
        "publishers",
    )
}

/// A passive observer of a run: subscribes to its states and commands and never publishes,
/// so the run goes on as if it were not there (up to [`MAX_OBSERVERS`] of them). It opens
/// the run's services, never creates them: the plant must have started.
pub struct Observer {
    _node: Node<Ipc>,
    states: Subscriber<Ipc, StateMsg, ()>,
    commands: Subscriber<Ipc, CommandMsg, ()>,
}

impl Observer {
    /// Observes run `service`; `None` while its services do not exist yet.
    pub fn open(service: &str) -> Result<Option<Self>, LinkError> {
        validate_service(service)?;
        quiet_iceoryx2();
        let node = NodeBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .map_err(failed("create node"))?;
        let exists = |part: &str| -> Result<Option<ServiceName>, LinkError> {
            let name = service_name(service, part)?;
            let there =
                ipc::Service::does_exist(&name, Config::global_config(), MessagingPattern::PublishSubscribe)
                    .map_err(failed("look up service"))?;
            Ok(there.then_some(name))
        };
        let (Some(state), Some(command)) = (exists("state")?, exists("command")?) else {
            return Ok(None);
        };
        let states = node
            .service_builder(&state)
            .publish_subscribe::<StateMsg>()
            .open()
            .map_err(failed("open state"))?
            .subscriber_builder()
            .create()
            .map_err(failed("state subscriber"))?;
        let commands = node
            .service_builder(&command)
            .publish_subscribe::<CommandMsg>()
            .open()
            .map_err(failed("open command"))?
            .subscriber_builder()
            .create()
            .map_err(failed("command subscriber"))?;
        Ok(Some(Observer {
            _node: node,
            states,
            commands,
        }))
    }

    /// The next state received, if any.
    pub fn next_state(&self) -> Result<Option<StateMsg>, LinkError> {
        Ok(self
            .states
            .receive()
            .map_err(failed("receive state"))?
            .map(|s| *s))
    }

    /// The next command received, if any.
    pub fn next_command(&self) -> Result<Option<CommandMsg>, LinkError> {
        Ok(self
            .commands
            .receive()
            .map_err(failed("receive command"))?
            .map(|s| *s))
    }
}

fn event(node: &Node<Ipc>, service: &str, part: &str) -> Result<EventFactory<Ipc>, LinkError> {
    let opened = node
        .service_builder(&service_name(service, part)?)
        .event()
        .max_notifiers(1)
        .max_listeners(MAX_SUBSCRIBERS)
        .max_nodes(MAX_NODES)
        .open_or_create();
    owned(
        opened,
        |f| f.static_config().max_notifiers(),
        service,
        part,
        "notifiers",
    )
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

/// Whether the node with id `id` is registered and alive (a node of the same name started
/// since is another node).
fn id_alive(id: &UniqueNodeId) -> bool {
    let mut alive = false;
    let _ = Node::<Ipc>::list(Config::global_config(), |state| {
        if let NodeState::Alive(v) = &state {
            if v.id() == id {
                alive = true;
                return CallbackProgression::Stop;
            }
        }
        CallbackProgression::Continue
    });
    alive
}

/// The node that owns the publisher of `f`, if there is one.
fn publisher_owner<T: ZeroCopySend + std::fmt::Debug + Copy + 'static>(
    f: &PubSubFactory<Ipc, T, ()>,
) -> Option<UniqueNodeId> {
    let mut owner = None;
    f.dynamic_config().list_publishers(|p| {
        owner = Some(p.node_id);
        CallbackProgression::Stop
    });
    owner
}

/// The pid of the live node with id `id`, if there is one.
fn pid_of(id: &UniqueNodeId) -> Option<i32> {
    let mut pid = None;
    let _ = Node::<Ipc>::list(Config::global_config(), |state| {
        if let NodeState::Alive(v) = &state {
            if v.id() == id {
                pid = v.details().as_ref().map(|d| d.process_id().value());
                return CallbackProgression::Stop;
            }
        }
        CallbackProgression::Continue
    });
    pid
}

/// "service S is in use by pid P (what)": who owns the publisher of `f`.
fn in_use<T: ZeroCopySend + std::fmt::Debug + Copy + 'static>(
    f: &PubSubFactory<Ipc, T, ()>,
    service: &str,
    what: &str,
) -> LinkError {
    let pid = publisher_owner(f).as_ref().and_then(pid_of);
    LinkError::InUse(match pid {
        Some(p) => format!("service {service} is in use by pid {p} ({what})"),
        None => format!("service {service} is in use ({what})"),
    })
}

/// Whether a node named `name` is registered: Some(true) alive, Some(false) dead, None absent.
fn node_alive(name: &str) -> Option<bool> {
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

/// Receives until `got()` says so, `deadline` passes or `stop()` is true. Between checks it
/// spins (poll) or blocks on the listener (event) in slices of at most [`WAIT_SLICE`],
/// ending [`WAIT_GUARD`] before the deadline, and polls (yielding the core) from there; a
/// wake-up without data and an interrupted wait (`InterruptSignal`: a caught signal,
/// SIGSTOP and SIGCONT) are not timeouts: it re-checks and waits on.
fn wait_until(
    listener: &Listener<Ipc>,
    mode: WaitMode,
    deadline: Instant,
    stop: &dyn Fn() -> bool,
    mut got: impl FnMut() -> Result<bool, LinkError>,
) -> Result<bool, LinkError> {
    loop {
        if got()? {
            return Ok(true);
        }
        let now = Instant::now();
        if now >= deadline || stop() {
            return Ok(false);
        }
        let left = deadline - now;
        match mode {
            WaitMode::Poll => std::hint::spin_loop(),
            WaitMode::Event if left <= WAIT_GUARD => std::thread::yield_now(),
            WaitMode::Event => match listener.timed_wait(|_| {}, (left - WAIT_GUARD).min(WAIT_SLICE)) {
                Ok(_) | Err(ListenerWaitError::InterruptSignal) => {}
                Err(e) => return Err(LinkError::Failed(format!("iceoryx2: wait on event: {e:?}"))),
            },
        }
    }
}

/// The plant's end.
pub struct IceoryxPlant {
    node: Node<Ipc>,
    service: String,
    mode: WaitMode,
    run_id: u64,
    command_service: PubSubFactory<Ipc, CommandMsg, ()>,
    /// The node whose READY of this run came last: the one the run's liveness is about.
    served_by: Option<UniqueNodeId>,
    config_pub: Publisher<Ipc, ConfigMsg, ()>,
    state_pub: Publisher<Ipc, StateMsg, ()>,
    command_sub: Subscriber<Ipc, CommandMsg, ()>,
    state_ready: Notifier<Ipc>,
    command_ready: Listener<Ipc>,
}

impl IceoryxPlant {
    /// Opens (or creates) the services of run `service`, takes the plant's side of them (a
    /// second plant is refused: [`LinkError::InUse`]) and publishes the configuration.
    pub fn open(service: &str, mode: WaitMode, config: &ConfigMsg) -> Result<Self, LinkError> {
        validate_service(service)?;
        quiet_iceoryx2();
        cleanup_stale_nodes();
        let node = create_node(&plant_node_name(service))?;
        let config_service = pubsub::<ConfigMsg>(&node, service, "config", 1)?;
        let state_service = pubsub::<StateMsg>(&node, service, "state", 0)?;
        let command_service = pubsub::<CommandMsg>(&node, service, "command", 0)?;
        let state_ready = event(&node, service, "state-ready")?;
        let command_ready = event(&node, service, "command-ready")?;
        let config_pub = config_service.publisher_builder().create().map_err(|e| match e {
            PublisherCreateError::ExceedsMaxSupportedPublishers => {
                in_use(&config_service, service, "another plant")
            }
            e => failed("config publisher")(e),
        })?;
        let state_pub = state_service.publisher_builder().create().map_err(|e| match e {
            PublisherCreateError::ExceedsMaxSupportedPublishers => {
                in_use(&state_service, service, "another plant")
            }
            e => failed("state publisher")(e),
        })?;
        let ep = IceoryxPlant {
            command_sub: command_service
                .subscriber_builder()
                .create()
                .map_err(failed("command subscriber"))?,
            state_ready: state_ready.notifier_builder().create().map_err(|e| match e {
                NotifierCreateError::ExceedsMaxSupportedNotifiers => {
                    LinkError::InUse(format!("service {service} is in use (another plant's notifier)"))
                }
                e => failed("state notifier")(e),
            })?,
            command_ready: command_ready
                .listener_builder()
                .create()
                .map_err(failed("command listener"))?,
            config_pub,
            state_pub,
            node,
            service: service.to_string(),
            mode,
            run_id: config.run_id,
            command_service,
            served_by: None,
        };
        ep.config_pub.send_copy(*config).map_err(failed("send config"))?;
        Ok(ep)
    }
}

impl PlantLink for IceoryxPlant {
    fn offer_config(&mut self) -> Result<(), LinkError> {
        // iceoryx2 delivers history when the publisher updates its connections.
        self.config_pub
            .update_connections()
            .map_err(failed("update config connections"))
    }

    fn send_state(&mut self, s: &StateMsg) -> Result<(), LinkError> {
        self.state_pub.send_copy(*s).map_err(failed("send state"))?;
        self.state_ready.notify().map_err(failed("notify state"))?;
        Ok(())
    }

    fn recv_command(
        &mut self,
        deadline: Instant,
        stop: &dyn Fn() -> bool,
    ) -> Result<Option<CommandMsg>, LinkError> {
        let mut got = None;
        let sub = &self.command_sub;
        wait_until(&self.command_ready, self.mode, deadline, stop, || {
            got = sub.receive().map_err(failed("receive command"))?.map(|s| *s);
            Ok(got.is_some())
        })?;
        if got.is_some_and(|c| c.run_id == self.run_id && c.kind == COMMAND_READY) {
            // The node that sent it owns the command side (one publisher): from now on the
            // run's node is that one, by its id.
            self.served_by = publisher_owner(&self.command_service);
        }
        Ok(got)
    }

    /// The node that joined the run (its last READY), by its iceoryx2 id: a replacement
    /// started under the same name is not it, so a node killed and replaced at once is
    /// gone, not silent (was: any node of the run's name kept it alive, and the dead
    /// node's silence was a stall). Before any READY: any node of the run's name.
    fn node(&mut self) -> Peer {
        self.node.try_cleanup_dead_nodes();
        let alive = match &self.served_by {
            Some(id) => id_alive(id),
            None => node_alive(&controller_node_name(&self.service)) == Some(true),
        };
        if alive {
            Peer::Alive
        } else {
            Peer::Gone
        }
    }

    fn name(&self) -> String {
        format!("iceoryx2 service {}", self.service)
    }
}

/// The controller node's end.
pub struct IceoryxNode {
    node: Node<Ipc>,
    mode: WaitMode,
    /// The run served (the configuration taken) and its plant's node, by id.
    run: Option<(u64, Option<UniqueNodeId>)>,
    /// A configuration of another run came while serving: a new plant is on the service.
    superseded: Option<u64>,
    config_sub: Subscriber<Ipc, ConfigMsg, ()>,
    state_service: PubSubFactory<Ipc, StateMsg, ()>,
    state_sub: Subscriber<Ipc, StateMsg, ()>,
    command_pub: Publisher<Ipc, CommandMsg, ()>,
    state_ready: Listener<Ipc>,
    command_ready: Notifier<Ipc>,
}

impl IceoryxNode {
    /// Joins run `service` as its controller: takes the command side first, so that a
    /// second node is refused at once ([`LinkError::InUse`], naming the pid of the node that
    /// serves the run), then listens for the configuration and the states.
    pub fn open(service: &str, mode: WaitMode) -> Result<Self, LinkError> {
        validate_service(service)?;
        quiet_iceoryx2();
        let node = create_node(&controller_node_name(service))?;
        let command_service = pubsub::<CommandMsg>(&node, service, "command", 0)?;
        // Refused while another node holds the command side, for up to TAKEOVER_GRACE: a
        // node on its way out (an orphan that saw a new run's configuration) is waited for.
        let until = Instant::now() + TAKEOVER_GRACE;
        let retry = || {
            let again = Instant::now() < until;
            if again {
                cleanup_stale_nodes();
                std::thread::sleep(Duration::from_millis(20));
            }
            again
        };
        let command_pub = loop {
            match command_service.publisher_builder().create() {
                Ok(p) => break p,
                Err(PublisherCreateError::ExceedsMaxSupportedPublishers) if retry() => {}
                Err(PublisherCreateError::ExceedsMaxSupportedPublishers) => {
                    return Err(in_use(&command_service, service, "another controller node"))
                }
                Err(e) => return Err(failed("command publisher")(e)),
            }
        };
        let command_ready_service = event(&node, service, "command-ready")?;
        let command_ready = loop {
            match command_ready_service.notifier_builder().create() {
                Ok(n) => break n,
                Err(NotifierCreateError::ExceedsMaxSupportedNotifiers) if retry() => {}
                Err(NotifierCreateError::ExceedsMaxSupportedNotifiers) => {
                    return Err(LinkError::InUse(format!(
                        "service {service} is in use (another controller node's notifier)"
                    )))
                }
                Err(e) => return Err(failed("command notifier")(e)),
            }
        };
        let config = pubsub::<ConfigMsg>(&node, service, "config", 1)?;
        let state_service = pubsub::<StateMsg>(&node, service, "state", 0)?;
        let state_ready = event(&node, service, "state-ready")?;
        Ok(IceoryxNode {
            config_sub: config
                .subscriber_builder()
                .create()
                .map_err(failed("config subscriber"))?,
            state_sub: state_service
                .subscriber_builder()
                .create()
                .map_err(failed("state subscriber"))?,
            state_ready: state_ready
                .listener_builder()
                .create()
                .map_err(failed("state listener"))?,
            command_pub,
            command_ready,
            state_service,
            node,
            mode,
            run: None,
            superseded: None,
        })
    }
}

impl NodeLink for IceoryxNode {
    fn recv_config(
        &mut self,
        deadline: Instant,
        stop: &dyn Fn() -> bool,
    ) -> Result<Option<ConfigMsg>, LinkError> {
        loop {
            let mut got = None;
            while let Some(s) = self.config_sub.receive().map_err(failed("receive config"))? {
                got = Some(*s);
            }
            if let Some(c) = got {
                self.run = Some((c.run_id, publisher_owner(&self.state_service)));
                return Ok(got);
            }
            if Instant::now() >= deadline || stop() {
                return Ok(None);
            }
            // The configuration comes once and has no event of its own: poll gently.
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    fn send_command(&mut self, c: &CommandMsg) -> Result<(), LinkError> {
        self.command_pub.send_copy(*c).map_err(failed("send command"))?;
        self.command_ready.notify().map_err(failed("notify command"))?;
        Ok(())
    }

    fn recv_state(
        &mut self,
        deadline: Instant,
        stop: &dyn Fn() -> bool,
    ) -> Result<Option<StateMsg>, LinkError> {
        if self.superseded.is_some() {
            return Ok(None);
        }
        let mut got = None;
        let mut newer = None;
        let run = self.run.map(|(id, _)| id);
        let (sub, config_sub) = (&self.state_sub, &self.config_sub);
        wait_until(&self.state_ready, self.mode, deadline, stop, || {
            // A configuration of another run: a new plant took the service (its plant was
            // killed, with no end of run): this node's run is over.
            while let Some(c) = config_sub.receive().map_err(failed("receive config"))? {
                if run.is_some_and(|r| r != c.run_id) {
                    newer = Some(c.run_id);
                }
            }
            while let Some(s) = sub.receive().map_err(failed("receive state"))? {
                got = Some(*s);
            }
            Ok(got.is_some() || newer.is_some())
        })?;
        self.superseded = newer;
        Ok(got)
    }

    /// Gone when the state publisher is gone, or is another plant's than the one whose
    /// configuration this node took, or a configuration of another run came.
    fn plant(&mut self) -> Peer {
        if self.superseded.is_some() {
            return Peer::Gone;
        }
        self.node.try_cleanup_dead_nodes();
        if self.state_service.dynamic_config().number_of_publishers() == 0 {
            return Peer::Gone;
        }
        match self.run {
            Some((_, Some(plant))) if publisher_owner(&self.state_service) != Some(plant) => Peer::Gone,
            _ => Peer::Alive,
        }
    }

    fn superseded(&self) -> Option<u64> {
        self.superseded
    }
}
