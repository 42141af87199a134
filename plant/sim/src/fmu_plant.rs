//! A plant of the user's: an FMI 3.0 or 2.0 co-simulation FMU in place of the built-in CyberShip II
//! (`[plant] fmu = "..."` in a scenario, or `--plant FILE.fmu`). The loop hands it the
//! command held over a tick (set on the two inputs, one DoStep of Ts) and
//! reads the state back from six outputs; everything else (the controller, the link, the
//! faults outside the hull, the metrics) is the same run. docs/fmu.md gives the section.
//!
//! The FMU is the whole plant: the scenario's disturbance and the faults that act inside the
//! hull (`current`, `force`, `plant_change`) are refused with it, as the plant cannot put
//! them into a model it does not know; give the FMU's own through `parameters`.

use crate::error::PlantError;
use crate::scenario::Scenario;
use controller::VesselState;
use fmu_host::{Fmu, FmuFile, Instance, ModelDescription, VarType, Variable};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The `[plant]` section of a scenario.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PlantSection {
    /// The .fmu file (a relative path is the scenario file's directory's).
    pub fmu: String,
    /// The FMU's input variables that take the command.
    #[serde(default)]
    pub inputs: FmuInputs,
    /// The FMU's output variables that give the state.
    #[serde(default)]
    pub outputs: FmuOutputs,
    /// The FMU's parameters the scenario's `[initial]` state is written to before its
    /// initialization. Default: x0, y0, psi0, u0, v0, r0 where the FMU has all six (as the
    /// FMU of `plant fmu` has), else none, and then the FMU's own initial state must be the
    /// scenario's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial: Option<FmuOutputs>,
    /// Values of the FMU's parameters (Float64, Int32, UInt32, Boolean), set before its
    /// initialization.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub parameters: BTreeMap<String, toml::Value>,
}

impl PlantSection {
    /// The section of `fmu` with every mapping at its default (the names of `plant fmu`'s
    /// FMU) and no parameters: what `--plant FILE.fmu` means without a `[plant]` section.
    pub fn new(fmu: impl Into<String>) -> Self {
        PlantSection {
            fmu: fmu.into(),
            inputs: FmuInputs::default(),
            outputs: FmuOutputs::default(),
            initial: None,
            parameters: BTreeMap::new(),
        }
    }
}

/// The names of the two inputs.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct FmuInputs {
    pub tau_x: String,
    pub tau_z: String,
}

impl Default for FmuInputs {
    fn default() -> Self {
        FmuInputs {
            tau_x: "tau_x".into(),
            tau_z: "tau_z".into(),
        }
    }
}

/// The names of six variables, one per state component.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct FmuOutputs {
    pub x: String,
    pub y: String,
    pub psi: String,
    pub u: String,
    pub v: String,
    pub r: String,
}

impl Default for FmuOutputs {
    fn default() -> Self {
        FmuOutputs::suffixed("")
    }
}

impl FmuOutputs {
    fn suffixed(s: &str) -> Self {
        FmuOutputs {
            x: format!("x{s}"),
            y: format!("y{s}"),
            psi: format!("psi{s}"),
            u: format!("u{s}"),
            v: format!("v{s}"),
            r: format!("r{s}"),
        }
    }

    /// (state component, FMU variable) in the state's order.
    fn pairs(&self) -> [(&'static str, &str); 6] {
        [
            ("x", &self.x),
            ("y", &self.y),
            ("psi", &self.psi),
            ("u", &self.u),
            ("v", &self.v),
            ("r", &self.r),
        ]
    }
}

/// An FMU stepped as the plant.
pub struct FmuPlant {
    inst: Instance,
    inputs: [u32; 2],
    outputs: [u32; 6],
    /// The communication point of the next step (the sum of the steps so far, as FMI 3.0
    /// reads "the previous point plus its step").
    time: f64,
    pub state: VesselState<f64>,
    /// Kept alive as long as the instance (the library and its unpacked directory).
    _fmu: Fmu,
}

fn usage(fmu: &str, m: impl std::fmt::Display) -> PlantError {
    PlantError::usage(format!("[plant] fmu {fmu}: {m}"))
}

/// The variable `name` of the FMU for `role` ("input tau_x"), checked: scalar, of type
/// `ty`, of one of `causalities`.
fn find<'a>(
    d: &'a ModelDescription,
    file: &str,
    role: &str,
    name: &str,
    causalities: &[&str],
    types: &[VarType],
) -> Result<&'a Variable, PlantError> {
    let v = d.variable(name).ok_or_else(|| {
        let mut same: Vec<&str> = d
            .variables
            .iter()
            .filter(|v| causalities.contains(&v.causality.as_str()))
            .map(|v| v.name.as_str())
            .collect();
        same.truncate(20);
        usage(
            file,
            format!(
                "{role}: the FMU has no variable \"{name}\" (its {}: {})",
                causalities.join("/"),
                if same.is_empty() {
                    "none".to_string()
                } else {
                    same.join(", ")
                }
            ),
        )
    })?;
    if !causalities.contains(&v.causality.as_str()) {
        return Err(usage(
            file,
            format!(
                "{role}: \"{name}\" is a variable of causality {}, not {}",
                v.causality,
                causalities.join(" or ")
            ),
        ));
    }
    if !types.contains(&v.var_type) {
        return Err(usage(
            file,
            format!(
                "{role}: \"{name}\" is of type {}, not {}",
                v.var_type.name(),
                types.iter().map(|t| t.name()).collect::<Vec<_>>().join(" or ")
            ),
        ));
    }
    if v.is_array {
        return Err(usage(
            file,
            format!("{role}: \"{name}\" is an array, not a scalar"),
        ));
    }
    Ok(v)
}

impl FmuPlant {
    /// The FMU of `scenario`'s `[plant]` section, instantiated, its parameters and initial
    /// state set, initialized; its state after initialization the scenario's initial state.
    /// Every mapping error is an input error (exit 2) naming the variable.
    pub fn new(scenario: &Scenario, section: &PlantSection) -> Result<Self, PlantError> {
        let file = section.fmu.as_str();
        if scenario.disturbance.is_some() {
            return Err(usage(
                file,
                "the scenario has a [disturbance], which the built-in plant draws: an FMU is the whole plant, give it its own through [plant] parameters",
            ));
        }
        // The environment's faults (current, force, plant_change) act inside the hull.
        if let Some(f) = scenario.fault.iter().find(|f| f.target == "environment") {
            return Err(usage(
                file,
                format!(
                    "a `{}` fault acts inside the built-in hull; an FMU plant cannot take it (faults of the sensors, actuators, link and node can)",
                    f.kind
                ),
            ));
        }
        // The variables are checked against the description before the FMU's code is loaded.
        let archive = FmuFile::open(std::path::Path::new(file))
            .map_err(|e| PlantError::usage(format!("[plant] fmu {e}")))?;
        let d = archive.description();
        let f64_only = [VarType::Float64];
        let input = |role: &str, name: &str| -> Result<u32, PlantError> {
            Ok(find(d, file, role, name, &["input"], &f64_only)?.value_reference)
        };
        let inputs = [
            input("inputs.tau_x", &section.inputs.tau_x)?,
            input("inputs.tau_z", &section.inputs.tau_z)?,
        ];
        let mut outputs = [0u32; 6];
        for (o, (c, name)) in outputs.iter_mut().zip(section.outputs.pairs()) {
            *o = find(d, file, &format!("outputs.{c}"), name, &["output"], &f64_only)?.value_reference;
        }
        let has_params = |m: &FmuOutputs| {
            m.pairs()
                .iter()
                .all(|(_, n)| d.variable(n).is_some_and(|v| v.causality == "parameter"))
        };
        let initial = match &section.initial {
            Some(m) => Some(m.clone()),
            None => Some(FmuOutputs::suffixed("0")).filter(has_params),
        };
        // Parameters first, each checked against its declaration, then the initial state.
        let mut sets: Vec<(u32, VarType, toml::Value, String)> = Vec::new();
        for (name, value) in &section.parameters {
            let role = format!("parameters.{name}");
            let v = find(
                d,
                file,
                &role,
                name,
                &["parameter", "structuralParameter"],
                &[
                    VarType::Float64,
                    VarType::Int32,
                    VarType::UInt32,
                    VarType::Boolean,
                ],
            )?;
            sets.push((v.value_reference, v.var_type.clone(), value.clone(), role));
        }
        // The scenario's parameter set to an Int32 parameter `param_set` (0: cs2, 1:
        // cs2-table-literal), as `plant fmu`'s FMU takes it, unless [plant] parameters set it.
        if !section.parameters.contains_key("param_set") {
            if let Some(v) = d
                .variable("param_set")
                .filter(|v| v.causality == "parameter" && v.var_type == VarType::Int32)
            {
                let n = match scenario.param_set() {
                    controller::ParamSet::Cs2 => 0,
                    controller::ParamSet::Cs2TableLiteral => 1,
                };
                sets.push((
                    v.value_reference,
                    VarType::Int32,
                    toml::Value::Integer(n),
                    "param_set (the scenario's params)".into(),
                ));
            }
        }
        if let Some(m) = &initial {
            // A parameter set twice would be set to one of its values silently.
            if let Some((c, name)) = m
                .pairs()
                .into_iter()
                .find(|(_, n)| section.parameters.contains_key(*n))
            {
                return Err(usage(
                    file,
                    format!("parameters.{name} is also initial.{c}, which the scenario's [initial] sets: give it there"),
                ));
            }
            let s = scenario.initial_state().to_array();
            for ((c, name), value) in m.pairs().into_iter().zip(s) {
                let role = format!("initial.{c}");
                let v = find(d, file, &role, name, &["parameter"], &f64_only)?;
                sets.push((
                    v.value_reference,
                    VarType::Float64,
                    toml::Value::Float(value),
                    role,
                ));
            }
        }
        let fmu = archive
            .load()
            .map_err(|e| PlantError::usage(format!("[plant] fmu {e}")))?;
        let mut inst = fmu
            .instantiate("plant")
            .map_err(|e| PlantError::usage(format!("[plant] fmu {file}: {e}")))?;
        for (vr, ty, value, role) in &sets {
            set_value(&mut inst, *vr, ty, value).map_err(|e| usage(file, format!("{role}: {e}")))?;
        }
        let init = |inst: &mut Instance| -> Result<(), fmu_host::FmuError> {
            inst.enter_initialization(0.0)?;
            inst.exit_initialization()
        };
        init(&mut inst).map_err(|e| usage(file, format!("its initialization failed: {e}")))?;
        let mut plant = FmuPlant {
            inst,
            inputs,
            outputs,
            time: 0.0,
            state: VesselState::default(),
            _fmu: fmu,
        };
        plant.read_state().map_err(|e| usage(file, e.message()))?;
        let want = scenario.initial_state().to_array();
        let got = plant.state.to_array();
        let off = (0..6).find(|&i| (got[i] - want[i]).abs() > 1e-12 * (1.0 + want[i].abs()));
        if let Some(i) = off {
            let names = ["x", "y", "psi", "u", "v", "r"];
            return Err(usage(
                file,
                format!(
                    "after its initialization the FMU's state is {got:?}, the scenario's initial state {want:?} ({} differs){}",
                    names[i],
                    if initial.is_none() {
                        "; name the FMU's parameters that take the initial state in [plant] initial = { x = \"...\", ... }"
                    } else {
                        ""
                    }
                ),
            ));
        }
        Ok(plant)
    }

    fn read_state(&mut self) -> Result<(), PlantError> {
        let mut s = [0.0; 6];
        self.inst
            .get_f64(&self.outputs, &mut s)
            .map_err(|e| PlantError::run(format!("the FMU plant: {e}")))?;
        self.state = VesselState::from_array(s);
        Ok(())
    }

    /// One tick: the command held over `dt`, one DoStep, the state read back. A failed
    /// call is a run failure (exit 1; the rows so far are kept).
    pub fn advance(&mut self, tau_x: f64, tau_z: f64, dt: f64) -> Result<(), PlantError> {
        let run = |e: fmu_host::FmuError| PlantError::run(format!("the FMU plant: {e}"));
        self.inst.set_f64(&self.inputs, &[tau_x, tau_z]).map_err(run)?;
        self.inst.do_step(self.time, dt).map_err(run)?;
        self.time += dt;
        self.read_state()
    }
}

/// One parameter value, of the TOML type its declaration asks for.
fn set_value(inst: &mut Instance, vr: u32, ty: &VarType, value: &toml::Value) -> Result<(), String> {
    let e = |e: fmu_host::FmuError| format!("the FMU refused the value: {e}");
    match (ty, value) {
        (VarType::Float64, toml::Value::Float(x)) => inst.set_f64(&[vr], &[*x]).map_err(e),
        (VarType::Float64, toml::Value::Integer(i)) => inst.set_f64(&[vr], &[*i as f64]).map_err(e),
        (VarType::Int32, toml::Value::Integer(i)) => {
            let i = i32::try_from(*i).map_err(|_| format!("{i} is beyond an Int32"))?;
            inst.set_i32(&[vr], &[i]).map_err(e)
        }
        (VarType::UInt32, toml::Value::Integer(i)) => {
            let i = u32::try_from(*i).map_err(|_| format!("{i} is beyond a UInt32"))?;
            inst.set_u32(&[vr], &[i]).map_err(e)
        }
        (VarType::Boolean, toml::Value::Boolean(b)) => inst.set_bool(&[vr], &[*b]).map_err(e),
        (ty, v) => Err(format!(
            "a {} takes {}, got {v}",
            ty.name(),
            match ty {
                VarType::Float64 => "a number",
                VarType::Boolean => "true or false",
                _ => "an integer",
            }
        )),
    }
}
