//! modelDescription.xml as far as a co-simulation master needs it: the FMI version, the
//! instantiation token, the interfaces offered (co-simulation, model exchange) and the
//! variables with their value references, types and causalities (FMI 3.0 standard,
//! section 2.4).

use crate::FmuError;

/// The type of a variable, by its element name in `<ModelVariables>`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum VarType {
    Float64,
    Float32,
    Int32,
    UInt32,
    Boolean,
    /// Any other element (Int8 .. UInt64, String, Binary, Enumeration, Clock): named, not
    /// settable through this crate.
    Other(String),
}

impl VarType {
    /// The element name, as modelDescription.xml writes it.
    pub fn name(&self) -> &str {
        match self {
            VarType::Float64 => "Float64",
            VarType::Float32 => "Float32",
            VarType::Int32 => "Int32",
            VarType::UInt32 => "UInt32",
            VarType::Boolean => "Boolean",
            VarType::Other(s) => s,
        }
    }
}

/// One `<ModelVariables>` entry.
#[derive(Clone, Debug, PartialEq)]
pub struct Variable {
    pub name: String,
    pub value_reference: u32,
    pub var_type: VarType,
    /// `parameter`, `calculatedParameter`, `input`, `output`, `local`, `independent` or
    /// `structuralParameter` (FMI 3.0's default: `local`).
    pub causality: String,
    /// `constant`, `fixed`, `tunable`, `discrete` or `continuous`.
    pub variability: String,
    /// An array variable (a `<Dimension>` child): not a scalar.
    pub is_array: bool,
    /// The `start` attribute as written, if any.
    pub start: Option<String>,
}

/// The co-simulation interface (`<CoSimulation>`).
#[derive(Clone, Debug, PartialEq)]
pub struct CoSimulation {
    pub model_identifier: String,
    pub can_handle_variable_step: bool,
    /// The FMU's own integrator step, if it states one.
    pub fixed_internal_step: Option<f64>,
}

/// The FMI version of a description: 2.0 or 3.0.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FmiMajor {
    Fmi2,
    Fmi3,
}

/// What this crate reads of modelDescription.xml.
#[derive(Clone, Debug, PartialEq)]
pub struct ModelDescription {
    /// The `fmiVersion` attribute ("2.0", "3.0").
    pub fmi_version: String,
    pub major: FmiMajor,
    pub model_name: String,
    /// FMI 3.0's `instantiationToken`, FMI 2.0's `guid`.
    pub instantiation_token: String,
    pub co_simulation: Option<CoSimulation>,
    /// The model exchange interface's model identifier, if offered.
    pub model_exchange: Option<String>,
    pub variables: Vec<Variable>,
    /// The names of `<LogCategories>`.
    pub log_categories: Vec<String>,
}

impl ModelDescription {
    /// Parses the text of modelDescription.xml. An FMI 2.0 description, a missing root or a
    /// variable without a name or value reference is an error that says which.
    pub fn parse(xml: &str) -> Result<Self, FmuError> {
        let bad = |m: String| FmuError::Unusable(format!("modelDescription.xml: {m}"));
        let doc = roxmltree::Document::parse(xml).map_err(|e| bad(e.to_string()))?;
        let root = doc.root_element();
        if root.tag_name().name() != "fmiModelDescription" {
            return Err(bad(format!(
                "the root element is <{}>, not <fmiModelDescription>",
                root.tag_name().name()
            )));
        }
        let fmi_version = root.attribute("fmiVersion").unwrap_or("").to_string();
        let major = if fmi_version.starts_with("3.") {
            FmiMajor::Fmi3
        } else if fmi_version.starts_with("2.") {
            FmiMajor::Fmi2
        } else {
            return Err(FmuError::Unusable(format!(
                "an FMI {} FMU: FMI 2.0 and 3.0 co-simulation FMUs can be loaded",
                if fmi_version.is_empty() {
                    "(no fmiVersion)"
                } else {
                    &fmi_version
                }
            )));
        };
        let model_name = root.attribute("modelName").unwrap_or("").to_string();
        let token_name = match major {
            FmiMajor::Fmi3 => "instantiationToken",
            FmiMajor::Fmi2 => "guid",
        };
        let instantiation_token = root
            .attribute(token_name)
            .ok_or_else(|| bad(format!("no {token_name}")))?
            .to_string();
        let child = |name: &str| root.children().find(|n| n.has_tag_name(name));
        let co_simulation = match child("CoSimulation") {
            None => None,
            Some(cs) => Some(CoSimulation {
                model_identifier: cs
                    .attribute("modelIdentifier")
                    .ok_or_else(|| bad("<CoSimulation> without a modelIdentifier".into()))?
                    .to_string(),
                can_handle_variable_step: cs.attribute("canHandleVariableCommunicationStepSize")
                    == Some("true"),
                fixed_internal_step: match cs.attribute("fixedInternalStepSize") {
                    None => None,
                    Some(s) => Some(
                        s.trim()
                            .parse::<f64>()
                            .map_err(|_| bad(format!("fixedInternalStepSize \"{s}\" is not a number")))?,
                    ),
                },
            }),
        };
        let model_exchange =
            child("ModelExchange").map(|me| me.attribute("modelIdentifier").unwrap_or("").to_string());
        let mut variables = Vec::new();
        if let Some(vars) = child("ModelVariables") {
            for v in vars.children().filter(|n| n.is_element()) {
                variables.push(match major {
                    FmiMajor::Fmi3 => variable3(v),
                    FmiMajor::Fmi2 => variable2(v),
                }?);
            }
        }
        let log_categories = child("LogCategories")
            .map(|c| {
                c.children()
                    .filter(|n| n.has_tag_name("Category"))
                    .filter_map(|n| n.attribute("name").map(str::to_string))
                    .collect()
            })
            .unwrap_or_default();
        Ok(ModelDescription {
            log_categories,
            major,
            fmi_version,
            model_name,
            instantiation_token,
            co_simulation,
            model_exchange,
            variables,
        })
    }

    /// The variable named `name`.
    pub fn variable(&self, name: &str) -> Option<&Variable> {
        self.variables.iter().find(|v| v.name == name)
    }
}

fn bad(m: String) -> FmuError {
    FmuError::Unusable(format!("modelDescription.xml: {m}"))
}

/// A variable's name and value reference.
fn name_and_vr<'a>(v: roxmltree::Node<'a, '_>) -> Result<(&'a str, u32), FmuError> {
    let element = v.tag_name().name();
    let name = v
        .attribute("name")
        .ok_or_else(|| bad(format!("a <{element}> without a name")))?;
    let vr = v
        .attribute("valueReference")
        .ok_or_else(|| bad(format!("variable \"{name}\" has no valueReference")))?;
    let value_reference = vr.trim().parse::<u32>().map_err(|_| {
        bad(format!(
            "variable \"{name}\": valueReference \"{vr}\" is not a 32-bit unsigned number"
        ))
    })?;
    Ok((name, value_reference))
}

/// An FMI 3.0 variable: its element is its type (`<Float64 name=... />`).
fn variable3(v: roxmltree::Node<'_, '_>) -> Result<Variable, FmuError> {
    let (name, value_reference) = name_and_vr(v)?;
    let var_type = match v.tag_name().name() {
        "Float64" => VarType::Float64,
        "Float32" => VarType::Float32,
        "Int32" => VarType::Int32,
        "UInt32" => VarType::UInt32,
        "Boolean" => VarType::Boolean,
        other => VarType::Other(other.to_string()),
    };
    let default_variability = match var_type {
        VarType::Float64 | VarType::Float32 => "continuous",
        _ => "discrete",
    };
    Ok(Variable {
        name: name.to_string(),
        value_reference,
        var_type,
        causality: v.attribute("causality").unwrap_or("local").to_string(),
        variability: v
            .attribute("variability")
            .unwrap_or(default_variability)
            .to_string(),
        is_array: v.children().any(|c| c.has_tag_name("Dimension")),
        start: v.attribute("start").map(str::to_string),
    })
}

/// An FMI 2.0 variable: a `<ScalarVariable>` whose child element is its type (`<Real>` is
/// a Float64, `<Integer>` an Int32, `<Boolean>` a Boolean, as FMI 2.0's fmi2Real,
/// fmi2Integer and fmi2Boolean are C's double, int and int).
fn variable2(v: roxmltree::Node<'_, '_>) -> Result<Variable, FmuError> {
    let (name, value_reference) = name_and_vr(v)?;
    let ty = v.children().find(|c| c.is_element());
    let var_type = match ty.map(|t| t.tag_name().name()) {
        Some("Real") => VarType::Float64,
        Some("Integer") => VarType::Int32,
        Some("Boolean") => VarType::Boolean,
        Some(other) => VarType::Other(other.to_string()),
        None => return Err(bad(format!("variable \"{name}\" has no type element"))),
    };
    Ok(Variable {
        name: name.to_string(),
        value_reference,
        var_type,
        causality: v.attribute("causality").unwrap_or("local").to_string(),
        variability: v.attribute("variability").unwrap_or("continuous").to_string(),
        is_array: false,
        start: ty.and_then(|t| t.attribute("start")).map(str::to_string),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const MD: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="lag" instantiationToken="{abc}">
  <CoSimulation modelIdentifier="lag" canHandleVariableCommunicationStepSize="true" fixedInternalStepSize="0.01"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Float64 name="u" valueReference="1" causality="input" start="0" unit="N"/>
    <Float64 name="x" valueReference="2" causality="output"/>
    <Int32 name="n" valueReference="3" causality="parameter" variability="fixed" start="2"/>
    <Float64 name="a" valueReference="4" causality="output"><Dimension start="3"/></Float64>
    <String name="s" valueReference="5"/>
  </ModelVariables>
</fmiModelDescription>"#;

    #[test]
    fn a_description_gives_its_interfaces_and_variables() {
        let md = ModelDescription::parse(MD).unwrap();
        assert_eq!(md.instantiation_token, "{abc}");
        let cs = md.co_simulation.as_ref().unwrap();
        assert_eq!(cs.model_identifier, "lag");
        assert_eq!(cs.fixed_internal_step, Some(0.01));
        assert!(md.model_exchange.is_none());
        let u = md.variable("u").unwrap();
        assert_eq!((u.value_reference, u.causality.as_str()), (1, "input"));
        assert_eq!(u.variability, "continuous");
        let n = md.variable("n").unwrap();
        assert_eq!(
            (n.var_type.clone(), n.start.as_deref()),
            (VarType::Int32, Some("2"))
        );
        assert!(md.variable("a").unwrap().is_array);
        assert_eq!(md.variable("s").unwrap().causality, "local");
        assert_eq!(md.variable("s").unwrap().var_type.name(), "String");
    }

    #[test]
    fn an_fmi2_description_gives_its_scalar_variables() {
        let fmi2 = r#"<fmiModelDescription fmiVersion="2.0" modelName="m" guid="{g}">
  <CoSimulation modelIdentifier="m"/>
  <ModelVariables>
    <ScalarVariable name="u" valueReference="1" causality="input"><Real start="0" unit="N"/></ScalarVariable>
    <ScalarVariable name="n" valueReference="2" causality="parameter" variability="fixed"><Integer start="3"/></ScalarVariable>
    <ScalarVariable name="b" valueReference="3"><Boolean/></ScalarVariable>
    <ScalarVariable name="s" valueReference="4"><String/></ScalarVariable>
  </ModelVariables>
</fmiModelDescription>"#;
        let md = ModelDescription::parse(fmi2).unwrap();
        assert_eq!(
            (md.major, md.instantiation_token.as_str()),
            (FmiMajor::Fmi2, "{g}")
        );
        let u = md.variable("u").unwrap();
        assert_eq!(
            (u.var_type.clone(), u.causality.as_str(), u.start.as_deref()),
            (VarType::Float64, "input", Some("0"))
        );
        assert_eq!(md.variable("n").unwrap().var_type, VarType::Int32);
        assert_eq!(md.variable("b").unwrap().causality, "local");
        assert_eq!(md.variable("s").unwrap().var_type.name(), "String");
    }

    #[test]
    fn an_fmi1_or_broken_description_is_refused_with_what_is_wrong() {
        let fmi1 = r#"<fmiModelDescription fmiVersion="1.0" modelName="m" guid="g"/>"#;
        let e = ModelDescription::parse(fmi1).unwrap_err().to_string();
        assert!(e.contains("FMI 1.0") && e.contains("FMI 2.0 and 3.0"), "{e}");
        for (xml, says) in [
            ("<notxml", "modelDescription.xml"),
            ("<other/>", "not <fmiModelDescription>"),
            (r#"<fmiModelDescription fmiVersion="3.0"/>"#, "instantiationToken"),
            (r#"<fmiModelDescription fmiVersion="2.0"/>"#, "no guid"),
            (
                r#"<fmiModelDescription fmiVersion="3.0" instantiationToken="t"><ModelVariables><Float64 name="x" valueReference="-1"/></ModelVariables></fmiModelDescription>"#,
                "valueReference \"-1\"",
            ),
        ] {
            let e = ModelDescription::parse(xml).unwrap_err().to_string();
            assert!(e.contains(says), "{xml}: {e}");
        }
    }
}
