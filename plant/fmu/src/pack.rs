//! `plant-fmu-pack FILE.fmu`: the FMU of the CyberShip II plant, from this crate's library
//! (the cdylib built beside this program) and the model's own metadata, with the units
//! FMI 3.0 states through declared types (`Force`, `Moment`, `Position`, ...). Written to a
//! temporary name and renamed, so a failed pack leaves no half FMU. Exit 2 for bad
//! arguments, 1 for a failure.

use fmi::fmi3::schema;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The declared type (quantity and unit) of each Float64 variable, by name.
fn declared_type(name: &str) -> Option<&'static str> {
    Some(match name {
        "tau_x" | "force_surge" | "force_sway" => "Force",
        "tau_z" | "force_yaw" => "Moment",
        "x" | "y" | "x0" | "y0" => "Position",
        "psi" | "psi0" => "Angle",
        "u" | "v" | "u0" | "v0" => "Velocity",
        "r" | "r0" => "AngularVelocity",
        "time" | "noise_ts" => "Time",
        _ => return None,
    })
}

/// (type name, quantity, unit, SI exponents kg, m, s, rad).
const TYPES: [(&str, &str, &str, [i32; 4]); 7] = [
    ("Force", "Force", "N", [1, 1, -2, 0]),
    ("Moment", "Torque", "N.m", [1, 2, -2, 0]),
    ("Position", "Length", "m", [0, 1, 0, 0]),
    ("Angle", "Angle", "rad", [0, 0, 0, 1]),
    ("Velocity", "Velocity", "m/s", [0, 1, -1, 0]),
    ("AngularVelocity", "AngularVelocity", "rad/s", [0, 0, -1, 1]),
    ("Time", "Time", "s", [0, 0, 1, 0]),
];

fn model_description() -> Result<String, String> {
    let meta = cybership2::model_metadata();
    let mut variables = meta.model_variables;
    let mut structure = meta.model_structure;
    // The outputs are the state at the step's end: no input reaches them within a step (no
    // direct feedthrough, no algebraic loop for a master to solve). Without the attribute a
    // master must assume they depend on every input.
    for u in structure.unknowns.iter_mut() {
        if let schema::VariableDependency::Output(o) = u {
            o.dependencies = Some(fmi::schema::utils::AttrList(Vec::new()));
        }
    }
    for v in variables.variables.iter_mut() {
        if let schema::Variable::Float64(f) = v {
            f.declared_type = declared_type(&f.name).map(str::to_string);
        }
    }
    let units = TYPES
        .iter()
        .map(|&(_, _, unit, [kg, m, s, rad])| schema::Fmi3Unit {
            name: unit.to_string(),
            base_unit: Some(schema::BaseUnit {
                kg: (kg != 0).then_some(kg),
                m: (m != 0).then_some(m),
                s: (s != 0).then_some(s),
                rad: (rad != 0).then_some(rad),
                ..Default::default()
            }),
            ..Default::default()
        })
        .collect();
    let types = TYPES
        .iter()
        .map(|&(name, quantity, unit, _)| {
            schema::TypeDefinition::Float64(schema::Float64Type {
                name: name.to_string(),
                quantity: Some(quantity.to_string()),
                unit: Some(unit.to_string()),
                ..Default::default()
            })
        })
        .collect();
    let description = schema::Fmi3ModelDescription {
        fmi_version: "3.0".to_string(),
        model_name: "CyberShip2".to_string(),
        instantiation_token: cybership2::FMI3_INSTANTIATION_TOKEN.to_string(),
        description: Some(env!("CARGO_PKG_DESCRIPTION").to_string()),
        version: Some(env!("CARGO_PKG_VERSION").to_string()),
        license: Some(env!("CARGO_PKG_LICENSE").to_string()),
        generation_tool: Some(format!("plant-fmu {} (fmi-export)", env!("CARGO_PKG_VERSION"))),
        // No date: the same build packs the same bytes.
        generation_date_and_time: None,
        model_variables: variables,
        model_structure: structure,
        unit_definitions: Some(schema::UnitDefinitions { units }),
        // fmi-export's two categories, declared so that a master can turn them on by name
        // (its fmi3SetDebugLogging ignores the standard's "no names: all of them").
        log_categories: Some(schema::LogCategories {
            categories: [
                (
                    "logAll",
                    "the model's errors: why a parameter set or a step was refused",
                ),
                ("trace", "the FMI calls"),
            ]
            .into_iter()
            .map(|(name, d)| schema::Category {
                name: name.to_string(),
                description: Some(d.to_string()),
                ..Default::default()
            })
            .collect(),
        }),
        type_definitions: Some(schema::TypeDefinitions {
            type_definitions: types,
        }),
        default_experiment: Some(schema::DefaultExperiment {
            start_time: Some(0.0),
            stop_time: Some(400.0),
            step_size: Some(0.1),
            ..Default::default()
        }),
        co_simulation: Some(schema::Fmi3CoSimulation {
            model_identifier: "cybership2".to_string(),
            can_handle_variable_communication_step_size: Some(true),
            has_event_mode: Some(false),
            ..Default::default()
        }),
        ..Default::default()
    };
    fmi::schema::serialize(&description, false).map_err(|e| format!("modelDescription.xml: {e}"))
}

fn pack(out: &Path, library: &Path) -> Result<(), String> {
    let xml = model_description()?;
    let so = std::fs::read(library)
        .map_err(|e| format!("{}: {e} (build it: cargo build --release)", library.display()))?;
    // A name of this process's own: two packs into one directory at once do not write one
    // file together; each renames a whole FMU into place, the last one staying.
    let tmp = out.with_extension(format!("fmu.{}.partial", std::process::id()));
    let file = std::fs::File::create(&tmp).map_err(|e| format!("{}: {e}", tmp.display()))?;
    let mut zip = zip::ZipWriter::new(file);
    // A fixed time stamp: the same inputs pack the same bytes.
    let opts = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated)
        .last_modified_time(zip::DateTime::default());
    let write = |zip: &mut zip::ZipWriter<std::fs::File>, name: &str, bytes: &[u8]| -> Result<(), String> {
        zip.start_file(name, opts).map_err(|e| format!("{name}: {e}"))?;
        zip.write_all(bytes).map_err(|e| format!("{name}: {e}"))
    };
    let written = write(&mut zip, "modelDescription.xml", xml.as_bytes())
        .and_then(|()| write(&mut zip, "binaries/x86_64-linux/cybership2.so", &so))
        .and_then(|()| {
            zip.finish()
                .map(drop)
                .map_err(|e| format!("{}: {e}", tmp.display()))
        });
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    std::fs::rename(&tmp, out).map_err(|e| format!("{}: {e}", out.display()))
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [out] = args.as_slice() else {
        eprintln!("usage: plant-fmu-pack FILE.fmu");
        std::process::exit(2);
    };
    let out = PathBuf::from(out);
    if out.extension().is_none_or(|e| e != "fmu") {
        eprintln!("plant-fmu-pack: {} must end in .fmu", out.display());
        std::process::exit(2);
    }
    if !cfg!(all(target_os = "linux", target_arch = "x86_64")) {
        eprintln!("plant-fmu-pack: only x86_64-linux binaries are packed in this version");
        std::process::exit(2);
    }
    let library = std::env::current_exe()
        .map(|e| e.with_file_name("libcybership2.so"))
        .unwrap_or_default();
    if let Err(e) = pack(&out, &library) {
        eprintln!("plant-fmu-pack: {e}");
        std::process::exit(1);
    }
    println!("{}", out.display());
}
