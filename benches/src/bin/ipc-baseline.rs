//! Raw iceoryx2 publish-subscribe round trip, the baseline for `plant hil`'s lockstep round
//! trip: the same pattern (publish, notify an event, the other process waits on its
//! listener or polls, answers the same way) with payloads of the bridge's message sizes,
//! but no controller and no plant. The echo side is this binary re-started as a child.
//!
//! `cargo run --release -p benches --bin ipc-baseline -- [ROUND_TRIPS]`

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use std::time::{Duration, Instant};

type Ipc = ipc::Service;

/// The size of shm_bridge's StateMsg (72 bytes) and CommandMsg (112 bytes).
type Ping = [u64; 9];
type Pong = [u64; 14];

struct Side<
    Out: ZeroCopySend + Copy + std::fmt::Debug + 'static,
    In: ZeroCopySend + Copy + std::fmt::Debug + 'static,
> {
    _node: Node<Ipc>,
    publisher: Publisher<Ipc, Out, ()>,
    subscriber: Subscriber<Ipc, In, ()>,
    notifier: Notifier<Ipc>,
    listener: Listener<Ipc>,
}

fn side<Out, In>(svc: &str, out: &str, inp: &str) -> Side<Out, In>
where
    Out: ZeroCopySend + Copy + std::fmt::Debug + 'static,
    In: ZeroCopySend + Copy + std::fmt::Debug + 'static,
{
    set_log_level(LogLevel::Error);
    let node = NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .expect("node");
    let name = |p: &str| ServiceName::new(&format!("mbd-ship-baseline/{svc}/{p}")).expect("name");
    let po = node
        .service_builder(&name(out))
        .publish_subscribe::<Out>()
        .enable_safe_overflow(true)
        .open_or_create()
        .expect("out");
    let pi = node
        .service_builder(&name(inp))
        .publish_subscribe::<In>()
        .enable_safe_overflow(true)
        .open_or_create()
        .expect("in");
    let eo = node
        .service_builder(&name(&format!("{out}-ready")))
        .event()
        .open_or_create()
        .expect("out event");
    let ei = node
        .service_builder(&name(&format!("{inp}-ready")))
        .event()
        .open_or_create()
        .expect("in event");
    Side {
        publisher: po.publisher_builder().create().expect("publisher"),
        subscriber: pi.subscriber_builder().create().expect("subscriber"),
        notifier: eo.notifier_builder().create().expect("notifier"),
        listener: ei.listener_builder().create().expect("listener"),
        _node: node,
    }
}

fn receive<Out, In>(s: &Side<Out, In>, poll: bool, deadline: Instant) -> Option<In>
where
    Out: ZeroCopySend + Copy + std::fmt::Debug + 'static,
    In: ZeroCopySend + Copy + std::fmt::Debug + 'static,
{
    loop {
        if let Ok(Some(m)) = s.subscriber.receive() {
            return Some(*m);
        }
        let now = Instant::now();
        if now >= deadline {
            return None;
        }
        if poll {
            std::hint::spin_loop();
        } else {
            let _ = s.listener.timed_wait(|_| {}, deadline - now);
        }
    }
}

fn echo(svc: &str, poll: bool) {
    let s = side::<Pong, Ping>(svc, "pong", "ping");
    loop {
        let Some(p) = receive(&s, poll, Instant::now() + Duration::from_secs(5)) else {
            return;
        };
        if p[0] == u64::MAX {
            return;
        }
        let mut reply = [0u64; 14];
        reply[0] = p[0];
        s.publisher.send_copy(reply).expect("send");
        s.notifier.notify().expect("notify");
    }
}

fn measure(n: usize, poll: bool) -> Vec<u64> {
    let svc = format!("{}-{}", std::process::id(), if poll { "poll" } else { "event" });
    let s = side::<Ping, Pong>(&svc, "ping", "pong");
    let exe = std::env::current_exe().expect("exe");
    let mut child = std::process::Command::new(exe)
        .args(["--echo", &svc, if poll { "poll" } else { "event" }])
        .spawn()
        .expect("spawn echo");
    // Wait for the echo side to connect.
    let t0 = Instant::now();
    loop {
        let mut ping = [0u64; 9];
        ping[0] = u64::MAX - 1;
        s.publisher.send_copy(ping).expect("send");
        s.notifier.notify().expect("notify");
        if receive(&s, false, Instant::now() + Duration::from_millis(10)).is_some() {
            break;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "echo side did not connect"
        );
    }
    while s.subscriber.receive().ok().flatten().is_some() {}
    let mut rt = Vec::with_capacity(n);
    for k in 0..n as u64 {
        let mut ping = [0u64; 9];
        ping[0] = k;
        let sent = Instant::now();
        s.publisher.send_copy(ping).expect("send");
        s.notifier.notify().expect("notify");
        loop {
            let p = receive(&s, poll, Instant::now() + Duration::from_secs(1)).expect("echo answers");
            if p[0] == k {
                break;
            }
        }
        rt.push(sent.elapsed().as_nanos() as u64);
    }
    let mut stop = [0u64; 9];
    stop[0] = u64::MAX;
    let _ = s.publisher.send_copy(stop);
    let _ = s.notifier.notify();
    let _ = child.wait();
    rt
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some("--echo") {
        echo(&args[2], args.get(3).map(String::as_str) == Some("poll"));
        return;
    }
    let n: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(20_000);
    println!("raw iceoryx2 round trip, {n} ping-pongs between two processes (72-byte ping, 112-byte pong)");
    for poll in [false, true] {
        let mut rt = measure(n, poll);
        rt.sort_unstable();
        let at = |q: f64| rt[((rt.len() - 1) as f64 * q).round() as usize] as f64 / 1e3;
        let total: u64 = rt.iter().sum();
        println!(
            "{:<6} p50 {:7.1} us  p99 {:7.1} us  max {:8.1} us  ({:.0} round trips/s)",
            if poll { "poll" } else { "event" },
            at(0.5),
            at(0.99),
            at(1.0),
            n as f64 / (total as f64 / 1e9)
        );
    }
}
