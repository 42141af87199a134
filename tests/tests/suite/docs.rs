//! What the documentation states about the code is the code's: the README's synopsis is
//! every subcommand's `--help`, docs/formats.md's protocol number, message sizes, offsets
//! and codes are those of `shm-bridge` and `wire` (the results tables of the README and
//! docs/results.md are checked with the runs they come from, in builtins.rs). A change of
//! the code that leaves a document behind fails here, naming both.

use controller::{BetaMode, ControllerKind, ParamSet, StepStatus, SurgeModelForm};
use core::mem::{align_of, offset_of, size_of};
use plant_sim::Scenario;
use shm_bridge::{CommandMsg, ConfigMsg, StateMsg};
use std::collections::BTreeSet;
use std::path::Path;
use std::process::Command;
use tests::hil::node_bin;
use tests::plant_bin;

fn doc(path: &str) -> String {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(path);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// The `--long` options in a text.
fn options(text: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    let b = text.as_bytes();
    let mut i = 0;
    while let Some(j) = text[i..].find("--") {
        let start = i + j;
        let mut end = start + 2;
        while end < b.len() && (b[end].is_ascii_lowercase() || b[end].is_ascii_digit() || b[end] == b'-') {
            end += 1;
        }
        let name = &text[start..end];
        // "--" alone, or a word like "-- --record" in prose.
        if name.len() > 3 && b[start + 2].is_ascii_lowercase() && (start == 0 || b[start - 1] != b'-') {
            out.insert(name.to_string());
        }
        i = end;
    }
    out
}

/// The options a `--help` lists (the lines that begin with an option), without `--help` and
/// `--version`.
fn help_options(program: &Path, sub: Option<&str>) -> BTreeSet<String> {
    let mut c = Command::new(program);
    if let Some(s) = sub {
        c.arg(s);
    }
    let o = c.arg("--help").output().unwrap();
    assert!(o.status.success(), "{} {sub:?} --help", program.display());
    let text = String::from_utf8(o.stdout).unwrap();
    text.lines()
        .map(str::trim_start)
        .filter(|l| l.starts_with("--") || l.starts_with('-') && l.get(2..4) == Some(", "))
        .flat_map(|l| {
            options(
                l.split_whitespace()
                    .take(2)
                    .collect::<Vec<_>>()
                    .join(" ")
                    .as_str(),
            )
        })
        .filter(|o| o != "--help" && o != "--version")
        .collect()
}

/// The README's synopsis: each command's options, by the command's first words.
fn synopsis() -> Vec<(String, BTreeSet<String>)> {
    let readme = doc("README.md");
    let start = readme.find("## The tool").expect("README: ## The tool");
    let block = &readme[start..];
    let body = &block[block.find("```text\n").expect("a ```text block") + 8..];
    let body = &body[..body.find("```").unwrap()];
    let mut cmds: Vec<(String, String)> = Vec::new();
    for line in body.lines() {
        let line = line.split(" # ").next().unwrap_or("");
        if line.starts_with("plant ") || line.starts_with("controller-node") {
            let words: Vec<&str> = line.split_whitespace().collect();
            let name = if words[0] == "plant" {
                format!("plant {}", words[1])
            } else {
                words[0].to_string()
            };
            cmds.push((name, line.to_string()));
        } else if let Some(last) = cmds.last_mut() {
            last.1 += line;
        }
    }
    cmds.into_iter().map(|(n, t)| (n, options(&t))).collect()
}

#[test]
fn the_readme_synopsis_is_every_subcommand_s_help() {
    let plant = plant_bin();
    let node = node_bin();
    let syn = synopsis();
    let names: Vec<&str> = syn.iter().map(|(n, _)| n.as_str()).collect();
    // Every subcommand `plant --help` lists (a new one cannot be left out of the README).
    let top = std::process::Command::new(plant).arg("--help").output().unwrap();
    let top = String::from_utf8_lossy(&top.stdout).to_string();
    let subs: Vec<String> = top
        .lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next().map(str::to_string))
        .filter(|s| s != "help")
        .collect();
    assert!(subs.len() >= 8, "plant --help lists {subs:?}");
    for sub in &subs {
        assert!(
            names.contains(&format!("plant {sub}").as_str()),
            "README's synopsis lacks plant {sub}"
        );
    }
    assert!(names.contains(&"controller-node"));
    for (name, documented) in &syn {
        let help = match name.strip_prefix("plant ") {
            Some(sub) => help_options(plant, Some(sub)),
            None => help_options(node, None),
        };
        let missing: Vec<_> = help.difference(documented).collect();
        let extra: Vec<_> = documented.difference(&help).collect();
        assert!(
            missing.is_empty() && extra.is_empty(),
            "README synopsis of `{name}`: lacks {missing:?}, names options --help does not have: {extra:?}"
        );
    }
}

/// The rows `| offset | type | field | ... |` of the section of docs/formats.md whose heading
/// starts with `### {name} `, and the heading's "N bytes, alignment A".
fn layout(formats: &str, name: &str) -> (usize, usize, Vec<(usize, String)>) {
    let start = formats
        .find(&format!("### {name} "))
        .unwrap_or_else(|| panic!("formats.md: ### {name}"));
    let section = &formats[start..];
    let heading = section.lines().next().unwrap();
    let num_before = |word: &str| -> usize {
        let i = heading.find(word).unwrap_or_else(|| panic!("{heading}: {word}"));
        heading[..i]
            .split(|c: char| !c.is_ascii_digit() && c != ',')
            .rfind(|s| !s.is_empty())
            .unwrap()
            .replace(',', "")
            .parse()
            .unwrap()
    };
    let size = num_before(" bytes");
    let align: usize = heading
        .rsplit("alignment ")
        .next()
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    // The first table of the section (a code table may follow it).
    let table = section
        .lines()
        .skip_while(|l| !l.starts_with("| offset "))
        .take_while(|l| l.starts_with('|'));
    let rows = table
        .filter_map(|l| {
            let cells: Vec<&str> = l.split('|').map(str::trim).collect();
            let offset = cells.get(1)?.parse::<usize>().ok()?;
            Some((offset, cells.get(3)?.trim_matches('`').to_string()))
        })
        .collect();
    (size, align, rows)
}

macro_rules! fields {
    ($t:ty: $($f:ident),* $(,)?) => {
        vec![$((offset_of!($t, $f), stringify!($f).to_string())),*]
    };
}

#[test]
fn formats_md_gives_the_message_layouts_of_the_code() {
    let formats = doc("docs/formats.md");
    let check = |name: &str, size: usize, align: usize, fields: Vec<(usize, String)>| {
        let (dsize, dalign, rows) = layout(&formats, name);
        assert_eq!(
            (dsize, dalign),
            (size, align),
            "formats.md: {name}'s size and alignment"
        );
        assert_eq!(rows, fields, "formats.md: {name}'s fields and offsets");
    };
    check(
        "StateMsg",
        size_of::<StateMsg>(),
        align_of::<StateMsg>(),
        fields!(StateMsg: run_id, seq, t, state, sent_ns, status, _reserved),
    );
    check(
        "CommandMsg",
        size_of::<CommandMsg>(),
        align_of::<CommandMsg>(),
        fields!(CommandMsg: run_id, seq, t, tau_x, tau_z, psi_d, u_d, y_e, pc, leg, waypoints_reached,
            qp_iter_heading, qp_iter_surge, status, precision_bits, kind, step_ns, sent_ns, node_pid, protocol),
    );
    check(
        "ConfigMsg",
        size_of::<ConfigMsg>(),
        align_of::<ConfigMsg>(),
        fields!(ConfigMsg: run_id, plant_pid, _reserved0, ts, method, param_set, n_waypoints, n_speed,
            waypoints, speed, delta, switch_distance, beta_time_constant, adaptive_gain, beta_mode,
            surge_model, heading, surge, qp_max_iter, flags),
    );
}

/// The number after `what` in `text`, e.g. "**4**" after "The protocol number is ".
fn number_after(text: &str, what: &str) -> Vec<u32> {
    text.match_indices(what)
        .map(|(i, _)| {
            let rest = text[i + what.len()..].trim_start_matches(['*', '`', ' ']);
            let digits: String = rest.chars().take_while(char::is_ascii_digit).collect();
            digits
                .parse()
                .unwrap_or_else(|_| panic!("no number after {what:?}: {rest:.40}"))
        })
        .collect()
}

#[test]
fn formats_md_gives_the_code_s_protocol_number_and_codes() {
    let formats = doc("docs/formats.md");
    let said = number_after(&formats, "The protocol number is ");
    assert_eq!(
        said,
        vec![wire::PROTOCOL],
        "formats.md states the protocol number once, as the code's"
    );
    // Nowhere else a number beside the protocol that could go stale ("now 3").
    assert!(
        !formats.contains("PROTOCOL`, now"),
        "a second statement of the protocol number"
    );
    // StepStatus codes: the `status` table of CommandMsg.
    let all = [
        StepStatus::Ok,
        StepStatus::QpFallback,
        StepStatus::InvalidMeasurement,
        StepStatus::ReconfigureFailed,
        StepStatus::TimeJump,
        StepStatus::BudgetExit,
    ];
    for s in all {
        // Exhaustive: a new status fails to compile here until it is in the list above.
        match s {
            StepStatus::Ok
            | StepStatus::QpFallback
            | StepStatus::InvalidMeasurement
            | StepStatus::ReconfigureFailed
            | StepStatus::TimeJump
            | StepStatus::BudgetExit => {}
        }
        let row = format!("| {} | `{s:?}` |", wire::step_status_code(s));
        assert!(formats.contains(&row), "formats.md lacks the status row {row}");
    }
    // The kinds of CommandMsg and the statuses of StateMsg.
    for (code, name) in [
        (wire::COMMAND_STEP, "STEP"),
        (wire::COMMAND_READY, "READY"),
        (wire::COMMAND_REFUSED, "REFUSED"),
        (wire::STATE_RUN, "RUN"),
        (wire::STATE_END, "END"),
    ] {
        assert!(
            formats.contains(&format!("{code} = {name}")),
            "formats.md: {code} = {name}"
        );
    }
    // The codes of ConfigMsg, as the encoder writes them.
    let sc = Scenario::builtin("paper").unwrap();
    let code_of = |m: ControllerKind, set: ParamSet, beta: BetaMode, surge: SurgeModelForm| {
        let mut c = sc.controller_config::<f64>(m).unwrap();
        c.guidance.beta_mode = beta;
        c.surge_model = surge;
        let w = wire::Config::encode(0, 0, set, &c);
        (w.method, w.param_set, w.beta_mode, w.surge_model)
    };
    let base = (ParamSet::Cs2, BetaMode::Adaptive, SurgeModelForm::Jacobian);
    for (m, label) in [
        (ControllerKind::Smpc, "SMPC"),
        (ControllerKind::Mbd, "MBD"),
        (ControllerKind::Coupled, "coupled"),
    ] {
        let code = code_of(m, base.0, base.1, base.2).0;
        assert!(
            formats.contains(&format!("{code} = {label}")),
            "formats.md: method {code} = {label}"
        );
    }
    for set in ParamSet::ALL {
        let code = code_of(ControllerKind::Mbd, set, base.1, base.2).1;
        assert!(
            formats.contains(&format!("{code} = `{}`", set.name())),
            "formats.md: param_set {code} = {}",
            set.name()
        );
    }
    for beta in BetaMode::ALL {
        let code = code_of(ControllerKind::Mbd, base.0, beta, base.2).2;
        assert!(
            formats.contains(&format!("{code} {}", beta.name())),
            "formats.md: beta_mode {code} {}",
            beta.name()
        );
    }
    for surge in SurgeModelForm::ALL {
        let code = code_of(ControllerKind::Mbd, base.0, base.1, surge).3;
        assert!(
            formats.contains(&format!("{code} {}", surge.name())),
            "formats.md: surge_model {code} {}",
            surge.name()
        );
    }
}
